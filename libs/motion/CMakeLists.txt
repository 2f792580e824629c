# Field algebra, the regression motion model, the phantom and its landmarks.
add_library(tidal_motion STATIC
  evaluation.cpp
  field_algebra.cpp
  landmarks.cpp
  model_building.cpp
  phantom.cpp
  regression_model.cpp
  surrogate_table.cpp
)
tidal_include_root(tidal_motion motion)
target_link_libraries(tidal_motion PUBLIC tidal_base tidal_volume Threads::Threads fmt::fmt)
# The model's evaluation must vectorise to run at memory bandwidth (ARCHITECTURE §5) whatever
# the build type (GCC's -O2 vectorises only trivially cheap loops), and give the same bits in
# every CPU-specific clone of its kernel, so no multiply-add contraction (replay is bit-exact).
set_source_files_properties(regression_model.cpp PROPERTIES COMPILE_OPTIONS "-O3;-ffp-contract=off")
