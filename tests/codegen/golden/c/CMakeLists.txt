# CMakeLists.txt - model "tiny" as a static library `tiny` (gideon-deploy 0.1.0).
# Generated file. Use: add_subdirectory(path/to/BUILD/c) and target_link_libraries(app PRIVATE tiny);
# the application includes "tiny.h". Several models: one add_subdirectory each (their symbols
# are prefixed: tiny_*).
cmake_minimum_required(VERSION 3.13)

add_library(tiny STATIC
    ${CMAKE_CURRENT_LIST_DIR}/gd_conv_s8.c
    ${CMAKE_CURRENT_LIST_DIR}/gd_elementwise_s8.c
    ${CMAKE_CURRENT_LIST_DIR}/gd_keypoints.c
    ${CMAKE_CURRENT_LIST_DIR}/gd_move_s8.c
    ${CMAKE_CURRENT_LIST_DIR}/gd_norm_s8.c
    ${CMAKE_CURRENT_LIST_DIR}/gd_pool_s8.c
    ${CMAKE_CURRENT_LIST_DIR}/tiny.c
    ${CMAKE_CURRENT_LIST_DIR}/tiny_weights.c
)
target_include_directories(tiny PUBLIC ${CMAKE_CURRENT_LIST_DIR})
set_target_properties(tiny PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
