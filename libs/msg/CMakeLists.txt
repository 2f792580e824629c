# The message types generated from messages/*.msg, and the code that walks their descriptors
# (CDR, JSON, an owning Buffer), written once for every message.
add_library(tidal_msg STATIC descriptor.cpp buffer.cpp cdr.cpp json.cpp)
tidal_include_root(tidal_msg msg)
target_link_libraries(tidal_msg PUBLIC nlohmann_json::nlohmann_json PRIVATE fmt::fmt)

file(GLOB msg_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/messages/*.msg)
tidal_add_messages(tidal_msg
  PACKAGE tidal_msgs
  NAMESPACE tidal::msg
  INCLUDE_PREFIX msg
  OUTPUT_ROOT ${CMAKE_BINARY_DIR}/generated
  MSG_FILES ${msg_files})
