"""What a shared library exports and which libraries it loads, read from its bytes (ELF, PE32+, Mach-O).

The native FMUs' cross-built binaries cannot run here; their tables can be read. Written from the formats'
specifications (ELF-64 gABI, Microsoft PE/COFF, Apple's mach-o/loader.h), no tool needed."""

from __future__ import annotations

import struct
from dataclasses import dataclass


@dataclass(frozen=True)
class Linkage:
    exports: frozenset[str]  # the defined global symbols a host can look up
    imports: tuple[str, ...]  # the libraries (DLLs, dylibs, sonames) it needs, in file order


def _cstring(data: bytes, offset: int) -> str:
    return data[offset:data.index(b"\0", offset)].decode("ascii", "replace")


# --- ELF-64, little endian ----------------------------------------------------------------------

def elf_linkage(data: bytes) -> Linkage:
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1, "not a little-endian ELF-64 file"
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]
    exports, imports = set(), []
    for _name, kind, _flags, _addr, offset, size, link, _info, _align, entsize in sections:
        strings = sections[link][4]
        if kind == 11:  # SHT_DYNSYM: Elf64_Sym (name, info, other, shndx, value, size)
            for k in range(1, size // entsize):
                st_name, st_info, _other, st_shndx = struct.unpack_from("<IBBH", data, offset + k * entsize)
                if st_info >> 4 in (1, 2) and st_shndx != 0:  # GLOBAL or WEAK, defined
                    exports.add(_cstring(data, strings + st_name))
        elif kind == 6:  # SHT_DYNAMIC: (tag, value) pairs; DT_NEEDED = 1
            for k in range(size // 16):
                tag, value = struct.unpack_from("<qQ", data, offset + 16 * k)
                if tag == 1:
                    imports.append(_cstring(data, strings + value))
    return Linkage(frozenset(exports), tuple(imports))


# --- PE32+ (win64 DLL) --------------------------------------------------------------------------

def pe_linkage(data: bytes) -> Linkage:
    pe, = struct.unpack_from("<I", data, 0x3C)
    assert data[:2] == b"MZ" and data[pe:pe + 4] == b"PE\0\0", "not a PE file"
    machine, n_sections = struct.unpack_from("<HH", data, pe + 4)
    optional_size, = struct.unpack_from("<H", data, pe + 20)
    optional = pe + 24
    assert machine == 0x8664 and struct.unpack_from("<H", data, optional)[0] == 0x20B, "not an x86-64 PE32+ image"
    export_rva, _ = struct.unpack_from("<II", data, optional + 112)  # data directory 0
    import_rva, _ = struct.unpack_from("<II", data, optional + 120)  # data directory 1
    table = optional + optional_size
    sections = [struct.unpack_from("<8sIIII", data, table + 40 * k) for k in range(n_sections)]

    def at(rva: int) -> int:  # file offset of a relative virtual address
        for _name, virtual_size, address, raw_size, raw in sections:
            if address <= rva < address + max(virtual_size, raw_size):
                return rva - address + raw
        raise ValueError(f"RVA {rva:#x} is in no section")

    exports = set()
    if export_rva:
        n_names, = struct.unpack_from("<I", data, at(export_rva) + 24)
        names, = struct.unpack_from("<I", data, at(export_rva) + 32)
        for k in range(n_names):
            exports.add(_cstring(data, at(struct.unpack_from("<I", data, at(names) + 4 * k)[0])))
    imports = []
    descriptor = at(import_rva) if import_rva else None
    while descriptor is not None:
        fields = struct.unpack_from("<IIIII", data, descriptor)
        if not any(fields):
            break
        imports.append(_cstring(data, at(fields[3])))
        descriptor += 20
    return Linkage(frozenset(exports), tuple(imports))


# --- Mach-O (darwin64 dylib, universal or thin) ---------------------------------------------------

MACHO_CPU_NAMES = {0x01000007: "x86_64", 0x0100000C: "arm64"}


def macho_slices(data: bytes) -> dict[str, bytes]:
    """cpu name -> thin 64-bit Mach-O image; a thin file is its own one slice."""
    if data[:4] == b"\xca\xfe\xba\xbe":
        n, = struct.unpack_from(">I", data, 4)
        slices = {}
        for k in range(n):
            cpu, _sub, offset, size, _align = struct.unpack_from(">iiIII", data, 8 + 20 * k)
            slices[MACHO_CPU_NAMES.get(cpu, hex(cpu))] = data[offset:offset + size]
        return slices
    cpu, = struct.unpack_from("<i", data, 4)
    return {MACHO_CPU_NAMES.get(cpu, hex(cpu)): data}


def macho_linkage(data: bytes) -> Linkage:
    magic, _cpu, _sub, _filetype, n_commands = struct.unpack_from("<IiiII", data, 0)
    assert magic == 0xFEEDFACF, "not a thin 64-bit Mach-O image"
    exports, imports = set(), []
    command = 32
    for _ in range(n_commands):
        kind, size = struct.unpack_from("<II", data, command)
        if kind == 0x2:  # LC_SYMTAB: nlist_64 (strx, type, sect, desc, value)
            symbols, n_symbols, strings, _ = struct.unpack_from("<IIII", data, command + 8)
            for k in range(n_symbols):
                strx, n_type = struct.unpack_from("<IB", data, symbols + 16 * k)
                if n_type & 0x01 and n_type & 0x0E == 0x0E:  # N_EXT and N_SECT: an exported definition
                    exports.add(_cstring(data, strings + strx).removeprefix("_"))
        elif kind in (0xC, 0x80000018, 0x8000001F):  # LC_LOAD_DYLIB, LC_LOAD_WEAK_DYLIB, LC_REEXPORT_DYLIB
            name, = struct.unpack_from("<I", data, command + 8)
            imports.append(_cstring(data, command + name))
        command += size
    return Linkage(frozenset(exports), tuple(imports))
