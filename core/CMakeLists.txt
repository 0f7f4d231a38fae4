# trocar_rt: the real-time plumbing in core/rt (rings, mailbox, frame pool). Header-only and
# free of trocar_core's dependencies, so its tests build in seconds, also under ThreadSanitizer.
add_library(trocar_rt INTERFACE)
target_include_directories(trocar_rt INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar_rt INTERFACE Eigen3::Eigen Threads::Threads)
if(TROCAR_RT_ONLY)
  return()
endif()

# trocar_core: the method (geometry, models, simulator, I/O) without devices or threads.
# One folder per role; sources are picked up per folder.
file(GLOB TROCAR_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*/*.cpp)
add_library(trocar_core STATIC ${TROCAR_CORE_SOURCES})
target_include_directories(trocar_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar_core
  PUBLIC Eigen3::Eigen
  PRIVATE trocar_warnings ${OpenCV_LIBS} yaml-cpp spdlog::spdlog Ceres::ceres)
target_include_directories(trocar_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# Built-in scenarios: config/scenarios/*.yaml compiled into the library, so `trocar simulate
# --scenario NAME` works wherever the binary is.
file(GLOB TROCAR_SCENARIO_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/scenarios/*.yaml)
set(TROCAR_SCENARIOS_CPP ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenarios.cpp)
add_custom_command(
  OUTPUT ${TROCAR_SCENARIOS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${TROCAR_SCENARIOS_CPP} "-DFILES=${TROCAR_SCENARIO_FILES}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/sim/embed_scenarios.cmake
  DEPENDS ${TROCAR_SCENARIO_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/sim/embed_scenarios.cmake
  VERBATIM)
target_sources(trocar_core PRIVATE ${TROCAR_SCENARIOS_CPP})

# The hot loops: the renderer (a 1080p stereo pair per simulated frame) and LK tracking. LK's
# patch sums may be reassociated (vectorised reductions; same binary, same result).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/sim/renderer.cpp PROPERTIES
  COMPILE_OPTIONS "-O3;-fno-math-errno;-fno-trapping-math")
set(TROCAR_LK_FLAGS -O3 -fno-math-errno -fno-trapping-math -fno-signed-zeros -fassociative-math)
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/frontend/lk_tracker.cpp PROPERTIES
  COMPILE_OPTIONS "${TROCAR_LK_FLAGS}")
# The same kernel for AVX2+FMA, picked at run time by CPUID (the baseline build stays x86-64).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/frontend/lk_tracker_avx2.cpp PROPERTIES
    COMPILE_OPTIONS "${TROCAR_LK_FLAGS};-mavx2;-mfma")
endif()
