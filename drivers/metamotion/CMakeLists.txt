# MbientLab MetaMotion boards.
# trocar_metawear: the MetaWear protocol (codec, USB framing, stamp de-jittering), the links
#   (BLE through BlueZ over D-Bus, USB CDC serial) and the board look-alike the tests and the
#   emulated rig run the real code against. No dependency on trocar_core, so its tests and
#   fuzz targets build in seconds.
# trocar_metamotion: a board session over a link (discover, tear down, configure, stream,
#   reconnect) delivering ImuSample / MagSample, and the simulator's feed for the look-alike.
set(TROCAR_METAMOTION_SESSION_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/metamotion_board.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/emulated_link.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sim_board_feed.cpp)
file(GLOB TROCAR_METAWEAR_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM TROCAR_METAWEAR_SOURCES ${TROCAR_METAMOTION_SESSION_SOURCES})
add_library(trocar_metawear STATIC ${TROCAR_METAWEAR_SOURCES})
target_include_directories(trocar_metawear PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(trocar_metawear
  PUBLIC Threads::Threads
  PRIVATE trocar_warnings SDBusCpp::sdbus-c++ PkgConfig::LIBUSB spdlog::spdlog)

add_library(trocar_metamotion STATIC ${TROCAR_METAMOTION_SESSION_SOURCES})
target_link_libraries(trocar_metamotion
  PUBLIC trocar_metawear trocar_core
  PRIVATE trocar_warnings spdlog::spdlog)
