# trocar_v4l2: V4L2 stereo capture (streaming MMAP I/O behind a syscall seam), pixel-format
# conversion to the odometry's grey images, and the in-process V4L2 device emulator that the
# tests and the emulated live source run the real driver code against.
find_package(JPEG 62 REQUIRED)  # libjpeg-turbo: the JPEG library OpenCV already links
file(GLOB TROCAR_V4L2_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(trocar_v4l2 STATIC ${TROCAR_V4L2_SOURCES})
target_include_directories(trocar_v4l2 PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar_v4l2
  PUBLIC trocar_core Threads::Threads
  PRIVATE trocar_warnings JPEG::JPEG spdlog::spdlog ${OpenCV_LIBS})
# The per-pixel loops (luma extraction at 1080p60 per eye).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/pixel_format.cpp PROPERTIES
  COMPILE_OPTIONS "-O3")
