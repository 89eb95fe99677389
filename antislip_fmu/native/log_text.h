/* log_text.h: a message as data for an FMI logger, shared by the FMU's entry and its layer.
 *
 * The logger's message argument is a printf format, but hosts that cannot read variadic arguments
 * (ctypes callbacks such as FMPy's) print it as it is. So every text goes there with each '%'
 * doubled: a format without conversions, which a printf-style host shows as the text itself and a
 * verbatim host as the text with its (rare) percent signs doubled; no text can make a host read
 * arguments.
 */
#ifndef ANTISLIP_LOG_TEXT_H
#define ANTISLIP_LOG_TEXT_H

#include <stddef.h>

/* Copy text into out[0..size) with every '%' doubled, cut (never mid-escape) where it does not fit. */
static inline void antislip_escape_percent(const char *text, char *out, size_t size) {
    size_t n = 0;
    if (size == 0) return;
    for (const char *p = text; *p && n + 2 < size; p++) {
        if (*p == '%') out[n++] = '%';
        out[n++] = *p;
    }
    out[n] = '\0';
}

#endif
