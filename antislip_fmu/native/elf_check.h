/* elf_check.h: is a shared library file complete, before the dynamic loader maps it?
 *
 * glibc's loader maps each loadable segment of a library as its headers describe it; in a file cut
 * short (a truncated download, a broken archive member) the segments reach past the end of the
 * file, and the first access to them kills the process with SIGBUS instead of failing dlopen. So
 * the FMU's own libraries are checked first: an ELF64 header, and every PT_LOAD segment within the
 * file. Anything else (a foreign format, a wrong machine) dlopen itself reports as an error.
 */
#ifndef ANTISLIP_ELF_CHECK_H
#define ANTISLIP_ELF_CHECK_H

#include <elf.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

/* 0 when path is an ELF64 file whose loadable segments lie within it; else -1 with why[]. */
static int antislip_elf_complete(const char *path, char *why, size_t size) {
    struct stat info;
    Elf64_Ehdr header;
    FILE *file = fopen(path, "rb");
    int ok = file && fstat(fileno(file), &info) == 0 && fread(&header, sizeof header, 1, file) == 1 &&
             memcmp(header.e_ident, ELFMAG, SELFMAG) == 0 && header.e_ident[EI_CLASS] == ELFCLASS64 &&
             header.e_phentsize == sizeof(Elf64_Phdr) &&
             header.e_phoff + (Elf64_Off)header.e_phnum * sizeof(Elf64_Phdr) <= (Elf64_Off)info.st_size;
    for (Elf64_Half k = 0; ok && k < header.e_phnum; k++) {
        Elf64_Phdr segment;
        ok = fseek(file, (long)(header.e_phoff + k * sizeof segment), SEEK_SET) == 0 &&
             fread(&segment, sizeof segment, 1, file) == 1 &&
             (segment.p_type != PT_LOAD || segment.p_offset + segment.p_filesz <= (Elf64_Off)info.st_size);
    }
    if (file) fclose(file);
    if (!ok) snprintf(why, size, "%.3000s is missing, unreadable, not a 64-bit library or cut short", path);
    return ok ? 0 : -1;
}

#endif
