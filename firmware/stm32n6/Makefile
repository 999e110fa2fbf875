# Build the STM32N6570-DK stub from a gideon-deploy BUILD directory (this Makefile lives in
# BUILD/firmware/stm32n6). Needs only arm-none-eabi-gcc; add -DGD_HAVE_CMSIS_DEVICE and the
# STM32CubeN6 include paths (CMSIS device header) to enable the NPU RAMs from the firmware.
BUILD ?= ../..
CC = arm-none-eabi-gcc
CFLAGS = -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -mcpu=cortex-m55 -mthumb \
         -mfloat-abi=hard -O2 -ffunction-sections -fdata-sections -DGD_USE_SECTIONS \
         -I$(BUILD)/c -I$(BUILD)/harness $(EXTRA_CFLAGS)
LDFLAGS = -nostdlib -nostartfiles -L$(BUILD)/c -T stm32n6.ld -Wl,--gc-sections -Wl,-Map=model.map
# BUILD/c holds only the firmware C (the model, its weights and kernels); with the cmsis-nn back end
# add the CMSIS-NN sources of BUILD/c/*.mk (CMSIS_NN_PATH) to SRCS and its Include/ to CFLAGS.
SRCS = startup_stm32n6.c board.c main.c $(wildcard $(BUILD)/c/*.c)

model.elf: $(SRCS) stm32n6.ld
	$(CC) $(CFLAGS) $(LDFLAGS) $(SRCS) -o $@ -lm -lc -lgcc
	arm-none-eabi-size -A $@

clean:
	rm -f model.elf model.map
