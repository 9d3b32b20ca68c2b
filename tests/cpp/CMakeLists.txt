# C++ tests of the installed package (ctest): the example, finite-difference checks of a contact model
# and of the centroidal model, and solvers against each other. tools/cpp_package.sh configures, builds
# and runs them.
cmake_minimum_required(VERSION 3.18)
project(locomo_cpp_tests CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(locomo REQUIRED)
enable_testing()
add_executable(standing_quadruped ${CMAKE_CURRENT_SOURCE_DIR}/../../examples/cpp/standing_quadruped.cpp)
target_link_libraries(standing_quadruped PRIVATE locomo::multibody)
add_executable(test_derivatives test_derivatives.cpp)
target_link_libraries(test_derivatives PRIVATE locomo::multibody)
add_test(NAME example_standing_quadruped COMMAND standing_quadruped ${ANYMAL_URDF} ${ANYMAL_SRDF})
add_test(NAME contact_dynamics_derivatives COMMAND test_derivatives ${ANYMAL_URDF} ${ANYMAL_SRDF})
add_executable(test_centroidal test_centroidal.cpp)
target_link_libraries(test_centroidal PRIVATE locomo::centroidal)
add_test(NAME centroidal_derivatives_and_solve COMMAND test_centroidal)
