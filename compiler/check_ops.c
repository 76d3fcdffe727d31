/* check_ops.c: placeholder replaced below */
#include "compiler.h"
int check_ops(FILE *out, const Program *program, const Source *source) { (void)out; (void)program; (void)source; return 0; }
