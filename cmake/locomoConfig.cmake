# find_package(locomo): the static libraries locomo::core and locomo::centroidal (Eigen) and
# locomo::multibody (Pinocchio),
# installed by `cmake --install <build> --component cpp --prefix <dir>` (tools/cpp_package.sh).
# Their compile options (AVX2 flags, Eigen's alignment settings) come with the targets: a program built
# against locomo keeps the Eigen ABI of the prebuilt libpinocchio.
include(CMakeFindDependencyMacro)
find_dependency(Eigen3 NO_MODULE)
find_dependency(OpenMP COMPONENTS CXX)
find_dependency(pinocchio)
include("${CMAKE_CURRENT_LIST_DIR}/locomoTargets.cmake")
