# TOML configuration files whose errors name the file, line, table and key.
add_library(tidal_config STATIC toml_section.cpp)
tidal_include_root(tidal_config config)
target_link_libraries(tidal_config PUBLIC tidal_base PkgConfig::TOMLPLUSPLUS PRIVATE fmt::fmt)
