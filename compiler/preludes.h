/* preludes.h: the text every generated kernel file begins with, embedded
 * at build time from compiler/prelude/ (cmake/embed.cmake), where each is a
 * real header that the tests compile on its own. */
#ifndef DPP_PRELUDES_H
#define DPP_PRELUDES_H

extern const char prelude_header_c[];    /* prelude/header_c.h */
extern const char prelude_header_cuda[]; /* prelude/header_cuda.cuh */
extern const char prelude_common[];      /* prelude/common.h */
extern const char prelude_packet_c[];    /* prelude/packet_c.h */
extern const char prelude_prims_cuda[];  /* prelude/prims.cuh */

#endif
