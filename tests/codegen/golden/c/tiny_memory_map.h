/* tiny_memory_map.h - the memory map of "tiny" on target stm32n6.
 * Generated file: pool base addresses and sizes from the target description, arena sizes and
 * every tensor's byte offset inside its arena from the plan. Plain macros, so a linker script
 * (through the C preprocessor) can use them as well as C.
 */
#ifndef TINY_MEMORY_MAP_H
#define TINY_MEMORY_MAP_H

#define TINY_POOL_CPURAM1_BASE 0x34064000u
#define TINY_POOL_CPURAM1_SIZE 638976u
#define TINY_POOL_HYPERRAM_BASE 0x90000000u
#define TINY_POOL_HYPERRAM_SIZE 16777216u
#define TINY_POOL_NPURAM_BASE 0x34100000u
#define TINY_POOL_NPURAM_SIZE 2883584u
#define TINY_POOL_OCTOFLASH_BASE 0x70380000u
#define TINY_POOL_OCTOFLASH_SIZE 63963136u

#define TINY_ARENA_NPURAM_BYTES 5760
#define TINY_WEIGHTS_BYTES 1436

/* Tensor offsets inside their arenas (views share their base's offset). */
#define TINY_OFF_T0 3072 /* npuRAM: image (768 B) */
#define TINY_OFF_T1 0 /* npuRAM: r1 (3072 B) */
#define TINY_OFF_T2 3840 /* npuRAM: p1 (768 B) */
#define TINY_OFF_T3 0 /* npuRAM: r2 (768 B) */
#define TINY_OFF_T4 5376 /* npuRAM: s1o (384 B) */
#define TINY_OFF_T5 4992 /* npuRAM: score (384 B) */
#define TINY_OFF_T6 768 /* npuRAM: dwo (768 B) */
#define TINY_OFF_T7 768 /* npuRAM: res (768 B, view of dwo) */
#define TINY_OFF_T8 0 /* npuRAM: d1o (384 B) */
#define TINY_OFF_T9 4608 /* npuRAM: desc (384 B) */

#endif /* TINY_MEMORY_MAP_H */
