# A C++ program on locomo: configure with CMAKE_PREFIX_PATH holding locomo's install prefix and the
# Pinocchio/Eigen prefix (PyPI's cmeel.prefix), e.g. as tools/cpp_package.sh does.
cmake_minimum_required(VERSION 3.18)
project(locomo_example CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(locomo REQUIRED)
add_executable(standing_quadruped standing_quadruped.cpp)
target_link_libraries(standing_quadruped PRIVATE locomo::multibody)
