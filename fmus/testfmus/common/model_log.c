#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "model.h"

void model_log(ModelData *m, int status, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof(buf), fmt, ap);
    va_end(ap);
    /* importers may treat the message as a printf format */
    for (char *p = buf; *p; ++p) {
        if (*p == '%') *p = ' ';
    }
    if (m->log) m->log(m, status, buf);
}

void model_reset_values(ModelData *m) {
    memset(&m->s, 0, sizeof(ModelState));
    memcpy(m->s.v, START_VALUES, sizeof(START_VALUES));
    memcpy(m->s.i64, START_I64, sizeof(START_I64));
    memcpy(m->s.u64, START_U64, sizeof(START_U64));
    for (int i = 0; i < N_STR; ++i) {
        strncpy(m->s.str[i], START_STR[i], MODEL_STR_CAP - 1);
    }
    for (int i = 0; i < N_BIN; ++i) {
        m->s.bin_len[i] = START_BIN_LEN[i];
        memcpy(m->s.bin[i], START_BIN[i], START_BIN_LEN[i]);
    }
}

size_t model_var_size(const ModelData *m, unsigned vr) {
    if (vr >= N_VARS) return 0;
    if (VR_SIZE_REF[vr] >= 0) return (size_t)m->s.u64[VR_SIZE_REF[vr]]; /* a UInt64 */
    return (size_t)VR_SIZE[vr];
}
