#include <stdarg.h>
#include <stdio.h>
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
