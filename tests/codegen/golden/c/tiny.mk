# tiny.mk - model "tiny" for make (gideon-deploy 0.1.0). Generated file.
# Use: include path/to/BUILD/c/tiny.mk, then compile $(tiny_SRCS) with -I$(tiny_INCS)
# (C99) into your program; the application includes "tiny.h".
tiny_DIR := $(patsubst %/,%,$(dir $(lastword $(MAKEFILE_LIST))))
tiny_SRCS := $(tiny_DIR)/gd_conv_s8.c $(tiny_DIR)/gd_elementwise_s8.c $(tiny_DIR)/gd_keypoints.c $(tiny_DIR)/gd_move_s8.c $(tiny_DIR)/gd_norm_s8.c $(tiny_DIR)/gd_pool_s8.c $(tiny_DIR)/tiny.c $(tiny_DIR)/tiny_weights.c
tiny_INCS := $(tiny_DIR)
