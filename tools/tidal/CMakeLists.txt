add_executable(tidal main.cpp topic.cpp doctor.cpp)
target_link_libraries(tidal PRIVATE tidal_bus tidal_msg CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
