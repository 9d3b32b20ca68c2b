cmake_minimum_required(VERSION 3.18)
project(locomo VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# SIMD width of our Eigen code: AVX2+FMA when the building machine has them (auto), else the baseline
# of the architecture. Never -march=native: AVX code must keep the Eigen ABI of the prebuilt
# libpinocchio (built for the x86-64 baseline):
#  - EIGEN_MAX_ALIGN_BYTES=16 keeps the layout of every Eigen member (pinocchio::Model, Data, ...);
#  - EIGEN_MALLOC_ALREADY_ALIGNED=1 keeps plain malloc/free. Without it AVX Eigen frees through its own
#    32-byte aligned allocator the buffers that libpinocchio allocated with malloc (a segfault, seen).
# Eigen assumes only EIGEN_MAX_ALIGN_BYTES for heap buffers, which glibc's malloc (16 bytes) gives.
set(LOCOMO_SIMD "auto" CACHE STRING "SIMD instruction set of the C++ core: auto, avx2 or baseline")
if(LOCOMO_SIMD STREQUAL "auto")
  include(CheckCXXSourceRuns)
  check_cxx_source_runs("int main() { return !(__builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\")); }"
                        LOCOMO_HOST_HAS_AVX2)
  if(LOCOMO_HOST_HAS_AVX2 AND CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
    set(LOCOMO_SIMD_USED "avx2")
  else()
    set(LOCOMO_SIMD_USED "baseline")
  endif()
elseif(LOCOMO_SIMD MATCHES "^(avx2|baseline)$")
  set(LOCOMO_SIMD_USED "${LOCOMO_SIMD}")
else()
  message(FATAL_ERROR "LOCOMO_SIMD must be auto, avx2 or baseline (got '${LOCOMO_SIMD}')")
endif()
message(STATUS "locomo SIMD: ${LOCOMO_SIMD_USED}")

# Python, nanobind and Pinocchio all come from the active Python environment (PyPI wheels).
find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
execute_process(COMMAND "${Python_EXECUTABLE}" -c
                "import os,sys; print(next(p for p in (os.path.join(d,'cmeel.prefix') for d in sys.path) if os.path.isdir(p)))"
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_PREFIX RESULT_VARIABLE cmeel_rc)
if(NOT cmeel_rc EQUAL 0 OR NOT EXISTS "${CMEEL_PREFIX}")
  message(FATAL_ERROR "cmeel prefix not found: install pin, libpinocchio[build] and cmeel-eigen in this environment")
endif()
list(PREPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
find_package(nanobind CONFIG REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# Sources mirror the headers: cpp/src/<layer>/<concept>.cpp implements cpp/include/locomo/<layer>/<concept>.hpp.
# Unity builds (UNITY_BUILD, GROUP mode) compile the sources of one UNITY_GROUP as one translation unit;
# sources without a group are units of their own. The groups keep full builds as short as before the
# split (every unit pays for its headers and its own Eigen / Pinocchio template instances); small groups
# keep incremental rebuilds short (docs/performance.md, "Build times"). LOCOMO_UNITY_BUILD=OFF compiles
# every source alone (checks that each includes what it uses).
option(LOCOMO_UNITY_BUILD "Compile the C++ sources in unity groups" ON)
function(locomo_unity_groups target)  # locomo_unity_groups(target GROUP name sources... GROUP name ...)
  set_target_properties(${target} PROPERTIES UNITY_BUILD ${LOCOMO_UNITY_BUILD} UNITY_BUILD_MODE GROUP)
  foreach(arg ${ARGN})
    if(arg STREQUAL "GROUP")
      set(next_is_name TRUE)
    elseif(next_is_name)
      set(group "${target}_${arg}")
      set(next_is_name FALSE)
    else()
      set_source_files_properties(${arg} PROPERTIES UNITY_GROUP ${group})
    endif()
  endforeach()
endfunction()

# Core: only Eigen.
add_library(locomo_core STATIC
  cpp/src/core/state.cpp cpp/src/core/activation.cpp cpp/src/core/residual.cpp cpp/src/core/cost.cpp
  cpp/src/core/constraint.cpp cpp/src/core/action.cpp cpp/src/core/integrator.cpp cpp/src/core/memory.cpp
  cpp/src/core/problem.cpp cpp/src/core/models.cpp
  cpp/src/core/solver.cpp cpp/src/core/box_qp.cpp cpp/src/core/riccati.cpp cpp/src/core/solver_ddp.cpp
  cpp/src/core/solver_kkt.cpp cpp/src/core/solver_csqp.cpp)
target_include_directories(locomo_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
                                              $<INSTALL_INTERFACE:include>)
target_link_libraries(locomo_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_definitions(locomo_core PUBLIC EIGEN_DONT_PARALLELIZE)
if(LOCOMO_SIMD_USED STREQUAL "avx2")
  target_compile_options(locomo_core PUBLIC -mavx2 -mfma)
  target_compile_definitions(locomo_core PUBLIC EIGEN_MAX_ALIGN_BYTES=16 EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()
target_compile_options(locomo_core PRIVATE -Wall -Wextra)
locomo_unity_groups(locomo_core
  GROUP models cpp/src/core/state.cpp cpp/src/core/activation.cpp cpp/src/core/residual.cpp cpp/src/core/cost.cpp
               cpp/src/core/constraint.cpp
  GROUP actions cpp/src/core/action.cpp cpp/src/core/integrator.cpp cpp/src/core/models.cpp
  GROUP problem cpp/src/core/problem.cpp cpp/src/core/memory.cpp
  GROUP solvers cpp/src/core/solver.cpp cpp/src/core/box_qp.cpp cpp/src/core/riccati.cpp cpp/src/core/solver_kkt.cpp)

# Centroidal model (thesis ch. 2): only the core, one TU per concept (each compiles in seconds).
add_library(locomo_centroidal STATIC cpp/src/centroidal/contacts.cpp cpp/src/centroidal/action.cpp
                                     cpp/src/centroidal/residuals.cpp cpp/src/centroidal/activation_gmm.cpp)
target_link_libraries(locomo_centroidal PUBLIC locomo_core)
target_compile_options(locomo_centroidal PRIVATE -Wall -Wextra)

# Multibody: Pinocchio.
find_package(pinocchio REQUIRED)
add_library(locomo_multibody STATIC
  cpp/src/multibody/robot.cpp cpp/src/multibody/robot_build.cpp cpp/src/multibody/state.cpp cpp/src/multibody/data.cpp
  cpp/src/multibody/contacts.cpp cpp/src/multibody/dynamics.cpp cpp/src/multibody/impulse.cpp
  cpp/src/multibody/residuals.cpp)
target_link_libraries(locomo_multibody PUBLIC locomo_core pinocchio::pinocchio)
target_compile_options(locomo_multibody PRIVATE -Wall -Wextra)
# Contact and impulse dynamics share most of their Pinocchio and Eigen instances (one unit: a third less
# time than two); robot_build (URDF/SRDF parsers), contacts and residuals are units of their own.
locomo_unity_groups(locomo_multibody
  GROUP robot cpp/src/multibody/robot.cpp cpp/src/multibody/state.cpp cpp/src/multibody/data.cpp
  GROUP dynamics cpp/src/multibody/dynamics.cpp cpp/src/multibody/impulse.cpp)
# Pinocchio's headers take ~5–10 s to parse: once, for every unit of the library.
target_precompile_headers(locomo_multibody PRIVATE
  <pinocchio/algorithm/aba-derivatives.hpp> <pinocchio/algorithm/aba.hpp> <pinocchio/algorithm/center-of-mass.hpp>
  <pinocchio/algorithm/centroidal-derivatives.hpp> <pinocchio/algorithm/cholesky.hpp> <pinocchio/algorithm/crba.hpp>
  <pinocchio/algorithm/frames-derivatives.hpp> <pinocchio/algorithm/frames.hpp> <pinocchio/algorithm/jacobian.hpp>
  <pinocchio/algorithm/joint-configuration.hpp> <pinocchio/algorithm/kinematics-derivatives.hpp>
  <pinocchio/algorithm/kinematics.hpp> <pinocchio/algorithm/rnea-derivatives.hpp> <pinocchio/algorithm/rnea.hpp>
  <pinocchio/multibody/liegroup.hpp> <pinocchio/spatial.hpp>)

# The C++ package (not part of the Python wheel): `cmake --install <build> --component cpp --prefix DIR`
# installs the headers, the static libraries and a config for find_package(locomo), with the targets
# locomo::core and locomo::multibody (tools/cpp_package.sh builds examples/cpp and tests/cpp on it).
set_target_properties(locomo_core PROPERTIES EXPORT_NAME core)
set_target_properties(locomo_multibody PROPERTIES EXPORT_NAME multibody)
set_target_properties(locomo_centroidal PROPERTIES EXPORT_NAME centroidal)
add_library(locomo::core ALIAS locomo_core)
add_library(locomo::multibody ALIAS locomo_multibody)
add_library(locomo::centroidal ALIAS locomo_centroidal)
install(TARGETS locomo_core locomo_centroidal locomo_multibody EXPORT locomoTargets ARCHIVE DESTINATION lib COMPONENT cpp
        EXCLUDE_FROM_ALL)
install(DIRECTORY cpp/include/ DESTINATION include COMPONENT cpp EXCLUDE_FROM_ALL)
install(EXPORT locomoTargets NAMESPACE locomo:: DESTINATION lib/cmake/locomo COMPONENT cpp EXCLUDE_FROM_ALL)
install(FILES cmake/locomoConfig.cmake DESTINATION lib/cmake/locomo COMPONENT cpp EXCLUDE_FROM_ALL)

nanobind_add_module(_core NB_STATIC bindings/module.cpp bindings/core.cpp bindings/centroidal.cpp bindings/multibody.cpp
                    bindings/multibody_dynamics.cpp bindings/multibody_residuals.cpp)
target_link_libraries(_core PRIVATE locomo_core locomo_centroidal locomo_multibody)
target_compile_definitions(_core PRIVATE LOCOMO_WITH_MULTIBODY)
# libpinocchio lives in site-packages/cmeel.prefix/lib, next to the installed package.
set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib;${CMEEL_PREFIX}/lib"
                                       BUILD_WITH_INSTALL_RPATH OFF)
install(TARGETS _core LIBRARY DESTINATION locomo)
# What the build chose, read by locomo/__init__.py before it loads _core (an AVX2 build on a CPU
# without AVX2 gets a clear ImportError instead of an illegal instruction).
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/_build_config.py"
     "# Written by CMake at build time.\nSIMD = \"${LOCOMO_SIMD_USED}\"\n")
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/_build_config.py" DESTINATION locomo)

# Counts heap allocations (LD_PRELOAD) for the no-allocation tests.
add_library(locomo_alloc_counter SHARED tests/support/alloc_counter.c)
target_link_libraries(locomo_alloc_counter PRIVATE ${CMAKE_DL_LIBS})
install(TARGETS locomo_alloc_counter LIBRARY DESTINATION locomo)
