# tidal-render: the breathing patient in stereo, rays bent by /model/field (README.md). Built
# with the GL part (TIDAL_GL) only.

# The camera, transfer function (and its look file), CPU reference ray caster: no GL, for the
# tests and the service alike.
add_library(tidal_render_core STATIC camera.cpp transfer.cpp config.cpp rays.cpp reference.cpp skip_grid.cpp stereo.cpp)
tidal_include_root(tidal_render_core services/render)
target_link_libraries(tidal_render_core PUBLIC tidal_base tidal_volume tidal_motion tidal_config fmt::fmt)

# The GPU renderer: OpenGL 4.5 core through libepoxy, offscreen through EGL surfaceless.
add_library(tidal_render_gl STATIC gl.cpp shaders.cpp volume_renderer.cpp)
target_link_libraries(tidal_render_gl PUBLIC tidal_render_core PkgConfig::EPOXY)

# The service: the topics, the frame loop's parts, the HUD, the window, the video.
add_library(tidal_render_service STATIC render_service.cpp hud.cpp window.cpp video.cpp)
target_link_libraries(tidal_render_service PUBLIC tidal_render_gl tidal_bus tidal_msg PRIVATE glfw)

add_executable(tidal-render main.cpp)
target_link_libraries(tidal-render PRIVATE tidal_render_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-render RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
