# Device drivers: one folder per device family, one static library each.
add_subdirectory(v4l2)
add_subdirectory(metamotion)
