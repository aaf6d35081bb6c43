#include "quadrature.h"

/* Row: previous AB; column: new AB. */
const int8_t quad_table[16] = {
    /* 00 -> */ 0, -1, +1, QUAD_ERROR,
    /* 01 -> */ +1, 0, QUAD_ERROR, -1,
    /* 10 -> */ -1, QUAD_ERROR, 0, +1,
    /* 11 -> */ QUAD_ERROR, +1, -1, 0,
};
