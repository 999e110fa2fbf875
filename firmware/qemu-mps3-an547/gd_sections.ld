/* gd_sections.ld - INCLUDEd by mps3_an547.ld: the NAME_sections.ld of the models built with
 * --weights-in-sram (a BUILD writes its own copy); empty here. */
