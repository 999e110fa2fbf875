/* board.c - the STM32N6570-DK specifics the model needs, with the HAL plug-in points marked.
 *
 * Without ST's headers this builds and links (arm-none-eabi-gcc only); the register-level
 * NPU RAM enabling needs the CMSIS device header (stm32n6xx.h from STM32CubeN6): build with
 * -DGD_HAVE_CMSIS_DEVICE and the Cube include paths. Without it the enabling is left to
 * the boot stage (ST's FSBL does it in the getting-started projects) and the README says so.
 */
#include <stdint.h>

#if defined(GD_HAVE_CMSIS_DEVICE)
#include "stm32n6xx.h"
#endif

/* HAL plug-in point: HAL_Init(); SystemClock_Config(); (clocks, caches, xSPI memory-mapped mode). */
__attribute__((weak)) void gd_board_init(void)
{
}

void gd_board_enable_npu_ram(void)
{
#if defined(GD_HAVE_CMSIS_DEVICE)
    /* AXISRAM3..6 clocks (RCC MEMENR bits 0..3) and the NPU cache RAM, then take the SRAMs out
     * of shutdown (RAMCFG CR.SRAMSD), as ST's getting-started projects do. */
    RCC->MEMENR |= RCC_MEMENR_AXISRAM3EN | RCC_MEMENR_AXISRAM4EN | RCC_MEMENR_AXISRAM5EN | RCC_MEMENR_AXISRAM6EN;
    RCC->MEMENR |= RCC_MEMENR_CACHEAXIRAMEN;
    RAMCFG_SRAM2_AXI->CR &= ~RAMCFG_CR_SRAMSD;
    RAMCFG_SRAM3_AXI->CR &= ~RAMCFG_CR_SRAMSD;
    RAMCFG_SRAM4_AXI->CR &= ~RAMCFG_CR_SRAMSD;
    RAMCFG_SRAM5_AXI->CR &= ~RAMCFG_CR_SRAMSD;
    RAMCFG_SRAM6_AXI->CR &= ~RAMCFG_CR_SRAMSD;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
}

/* Output hook: the default writes to ITM stimulus port 0 (SWO) when a debugger enabled it.
 * HAL plug-in point: replace with HAL_UART_Transmit on the ST-LINK VCP (USART1). */
__attribute__((weak)) void gd_app_print(const char *text)
{
    volatile uint32_t *const itm_port0 = (volatile uint32_t *)0xE0000000u;
    const volatile uint32_t *const itm_ter = (const volatile uint32_t *)0xE0000E00u;
    if ((*itm_ter & 1u) == 0u) {
        return;
    }
    while (*text != '\0') {
        while (*itm_port0 == 0u) {
        }
        *(volatile uint8_t *)itm_port0 = (uint8_t)*text++;
    }
}

/* Input hook: fill the quantized input (camera + preprocessing in a real application).
 * The default writes a deterministic ramp so the stub runs without a camera. */
__attribute__((weak)) int gd_app_get_input(int index, int8_t *data, int32_t count)
{
    int32_t i;
    for (i = 0; i < count; ++i) {
        data[i] = (int8_t)((i * 7 + index * 13) % 256 - 128);
    }
    return 0;
}

/* DWT cycle counter (Armv8.1-M): DEMCR.TRCENA, unlock, CYCCNTENA. */
void gd_cycles_start(void)
{
    *(volatile uint32_t *)0xE000EDFCu |= (1u << 24);        /* DEMCR.TRCENA */
    *(volatile uint32_t *)0xE0001FB0u = 0xC5ACCE55u;         /* DWT_LAR unlock */
    *(volatile uint32_t *)0xE0001004u = 0u;                  /* DWT_CYCCNT */
    *(volatile uint32_t *)0xE0001000u |= 1u;                 /* DWT_CTRL.CYCCNTENA */
}

uint32_t gd_cycles_now(void)
{
    return *(volatile uint32_t *)0xE0001004u;
}
