/* gd_section.h - placement attributes of the generated code. Sections are used when
 * GD_USE_SECTIONS is defined (the firmware builds); a host build keeps the toolchain's
 * default placement. */
#ifndef GD_SECTION_H
#define GD_SECTION_H

#if defined(GD_USE_SECTIONS)
#define GD_SECTION(name) __attribute__((section(name)))
#else
#define GD_SECTION(name)
#endif
#define GD_ALIGNED(n) __attribute__((aligned(n)))

#endif /* GD_SECTION_H */
