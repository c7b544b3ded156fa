// Shared pieces of the libFuzzer targets (tests/fuzz/fuzz_*.cpp): a per-process scratch folder
// for the readers that take a path, and re-sealing of checksums so that a mutated binary input
// also reaches the parsing behind a reader's checksum check (each binary target runs its reader
// on the input as given and on the sealed copy). Header-only: each target is one translation unit.
#pragma once
#include <unistd.h>
#include <xxhash.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

namespace mf::fuzz {

// "<dir>/mf_fuzz_<pid>/<name>", <dir> = /dev/shm when there is one (memory: a file written per
// execution on a busy disk made the targets ten times slower), else the system temp folder. The
// folder is made on first use and removed at exit.
inline std::string scratch_path(const std::string& name) {
  static const std::filesystem::path dir = [] {
    std::error_code ec;
    const std::filesystem::path root =
        ::access("/dev/shm", W_OK) == 0 ? std::filesystem::path("/dev/shm") : std::filesystem::temp_directory_path();
    std::filesystem::path d = root / ("mf_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d, ec);
    static const std::string keep = d.string();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(keep, ec);
    });
    return d;
  }();
  return (dir / name).string();
}

// Writes bytes to `path` (truncating); aborts when the scratch file cannot be written (a broken
// harness, not a finding of the reader).
inline void write_file(const std::string& path, const void* data, size_t size) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || (size && std::fwrite(data, 1, size, f) != size) || std::fclose(f) != 0) {
    std::fprintf(stderr, "fuzz harness: cannot write %s\n", path.c_str());
    std::abort();
  }
}

inline void put_u64(std::string& b, size_t at, uint64_t v) { std::memcpy(&b[at], &v, 8); }

// A framed file (core/binary_io.h) made self-consistent: length field [16, 24) = size, header
// checksum [24, 32) = XXH3-64 of [0, 24), trailer = XXH3-64 of [0, size - 8). Inputs shorter
// than header + trailer (40 bytes) are left as they are.
inline std::string sealed_framed_file(const uint8_t* data, size_t size) {
  std::string b(reinterpret_cast<const char*>(data), size);
  if (size < 40) return b;
  put_u64(b, 16, size);
  put_u64(b, 24, XXH3_64bits(b.data(), 24));
  put_u64(b, size - 8, XXH3_64bits(b.data(), size - 8));
  return b;
}

// A .mfm model file (infer/model_file.h) made self-consistent: file size [16, 24) = size,
// payload checksum [48, 56) = XXH64 (seed 0) of bytes [64, size). Shorter inputs unchanged.
inline std::string sealed_model_file(const uint8_t* data, size_t size) {
  std::string b(reinterpret_cast<const char*>(data), size);
  if (size < 64) return b;
  put_u64(b, 16, size);
  put_u64(b, 48, XXH64(b.data() + 64, size - 64, 0));
  return b;
}

// The binary targets' one execution: the input written to the scratch file `name` and read by
// read(path), then its sealed copy (seal: sealed_framed_file or sealed_model_file) read the same.
template <class Seal, class Read>
void read_as_given_and_sealed(const std::string& name, const uint8_t* data, size_t size, Seal seal, Read read) {
  const std::string path = scratch_path(name);
  write_file(path, data, size);
  read(path);
  const std::string sealed = seal(data, size);
  write_file(path, sealed.data(), sealed.size());
  read(path);
}

// The folder of the repository's assets (compiled in by tests/fuzz/CMakeLists.txt).
inline std::string source_path(const std::string& rel) { return std::string(MF_SOURCE_DIR) + "/" + rel; }

}  // namespace mf::fuzz
