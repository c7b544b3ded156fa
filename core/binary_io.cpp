// Atomic writer, framed files and the bounds-checked reader (layout in binary_io.h).
#include "core/binary_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>

namespace mf::io {

static_assert(std::endian::native == std::endian::little, "binary file I/O assumes a little-endian host");

namespace {

using Kind = FramedFileError::Kind;

std::string label_or_path(const std::string& label, const std::string& path) {
  return label.empty() ? "'" + path + "'" : label;
}

[[noreturn]] void fail(Kind kind, const std::string& label, const std::string& what) {
  throw FramedFileError(kind, label + ": " + what);
}

std::string directory_of(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

XXH3_state_t* state_of(void* p) { return static_cast<XXH3_state_t*>(p); }

}  // namespace

std::string hex64(uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, v);
  return buf;
}

void ByteSink::str(const std::string& s) {
  if (s.size() > UINT32_MAX) throw std::invalid_argument("ByteSink::str: string of " + std::to_string(s.size()) + " bytes");
  u32(static_cast<uint32_t>(s.size()));
  write(s.data(), s.size());
}

// --- AtomicFileWriter ---

AtomicFileWriter::AtomicFileWriter(std::string path, std::string label)
    : path_(std::move(path)), label_(label_or_path(label, path_)) {
  tmp_ = path_ + ".tmp." + std::to_string(static_cast<long>(::getpid()));
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) fail(Kind::Io, label_, "cannot create '" + tmp_ + "': " + std::strerror(errno));
  hash_state_ = XXH3_createState();
  if (!hash_state_) {
    ::close(fd_);
    ::unlink(tmp_.c_str());
    throw std::bad_alloc();
  }
  XXH3_64bits_reset(state_of(hash_state_));
  buffer_.resize(size_t{1} << 20);
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    if (fd_ >= 0) ::close(fd_);
    ::unlink(tmp_.c_str());
  }
  XXH3_freeState(state_of(hash_state_));
}

void AtomicFileWriter::write(const void* p, size_t n) {
  XXH3_64bits_update(state_of(hash_state_), p, n);
  write_unhashed(p, n);
}

void AtomicFileWriter::write_unhashed(const void* p, size_t n) {
  if (committed_) throw std::logic_error("AtomicFileWriter: write after commit (" + path_ + ")");
  const char* src = static_cast<const char*>(p);
  written_ += n;
  while (n > 0) {
    const size_t take = std::min(n, buffer_.size() - used_);
    std::memcpy(buffer_.data() + used_, src, take);
    used_ += take;
    src += take;
    n -= take;
    if (used_ == buffer_.size()) flush();
  }
}

uint64_t AtomicFileWriter::digest() const { return XXH3_64bits_digest(state_of(hash_state_)); }

void AtomicFileWriter::flush() {
  size_t done = 0;
  while (done < used_) {
    const ssize_t w = ::write(fd_, buffer_.data() + done, used_ - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      fail(Kind::Io, label_, "write to '" + tmp_ + "' failed: " + std::strerror(errno));
    }
    done += static_cast<size_t>(w);
  }
  used_ = 0;
}

void AtomicFileWriter::commit(const StageHook& on_stage) {
  if (committed_) throw std::logic_error("AtomicFileWriter: commit twice (" + path_ + ")");
  flush();
  if (::fsync(fd_) != 0) fail(Kind::Io, label_, "fsync of '" + tmp_ + "' failed: " + std::strerror(errno));
  const int rc = ::close(fd_);
  fd_ = -1;
  if (rc != 0) fail(Kind::Io, label_, "close of '" + tmp_ + "' failed: " + std::strerror(errno));
  if (on_stage) on_stage("synced");
  if (::rename(tmp_.c_str(), path_.c_str()) != 0)
    fail(Kind::Io, label_, "cannot rename '" + tmp_ + "' over it: " + std::strerror(errno));
  committed_ = true;
  if (on_stage) on_stage("renamed");
  // Make the rename itself durable.
  const std::string dir = directory_of(path_);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) fail(Kind::Io, label_, "cannot open directory '" + dir + "' to fsync it: " + std::strerror(errno));
  const int sync_rc = ::fsync(dfd);
  const int err = errno;
  ::close(dfd);
  if (sync_rc != 0) fail(Kind::Io, label_, "fsync of directory '" + dir + "' failed: " + std::strerror(err));
}

// --- framed files ---

void write_frame_header(ByteSink& out, const char (&magic)[9], uint32_t version, uint64_t body_bytes) {
  const uint64_t total = kFrameHeaderBytes + body_bytes + kFrameTrailerBytes;
  char header[kFrameHeaderBytes];
  std::memcpy(header, magic, 8);
  const uint32_t flags = 0;
  std::memcpy(header + 8, &version, 4);
  std::memcpy(header + 12, &flags, 4);
  std::memcpy(header + 16, &total, 8);
  const uint64_t header_hash = XXH3_64bits(header, 24);
  std::memcpy(header + 24, &header_hash, 8);
  out.write(header, kFrameHeaderBytes);
}

void finish_framed_file(AtomicFileWriter& out, const AtomicFileWriter::StageHook& on_stage) {
  const uint64_t digest = out.digest();
  out.write_unhashed(&digest, 8);
  out.commit(on_stage);
}

void write_framed_file(const std::string& path, const char (&magic)[9], uint32_t version,
                       const std::function<void(ByteSink&)>& write_body, const std::string& label) {
  CountingSink count;
  write_body(count);
  AtomicFileWriter out(path, label);
  write_frame_header(out, magic, version, count.count);
  write_body(out);
  if (out.bytes_written() != kFrameHeaderBytes + count.count)
    throw std::logic_error("write_framed_file: the body wrote " + std::to_string(out.bytes_written() - kFrameHeaderBytes) +
                           " bytes, its sizing pass " + std::to_string(count.count) + " (" + path + ")");
  finish_framed_file(out);
}

FramedFile read_framed_file(const std::string& path, const char (&magic)[9], uint32_t min_version, uint32_t max_version,
                            const std::string& label_in) {
  const std::string label = label_or_path(label_in, path);
  FramedFile f;
  {
    std::FILE* fp = std::fopen(path.c_str(), "rb");
    if (!fp) fail(Kind::Io, label, std::string("cannot open: ") + std::strerror(errno));
    struct stat st;
    if (::fstat(::fileno(fp), &st) != 0) {
      const int err = errno;
      std::fclose(fp);
      fail(Kind::Io, label, std::string("cannot stat: ") + std::strerror(err));
    }
    if (S_ISDIR(st.st_mode)) {
      std::fclose(fp);
      fail(Kind::Io, label, "is a directory");
    }
    f.bytes.resize(static_cast<size_t>(st.st_size));
    const size_t got = f.bytes.empty() ? 0 : std::fread(f.bytes.data(), 1, f.bytes.size(), fp);
    std::fclose(fp);
    if (got != f.bytes.size()) fail(Kind::Io, label, "read failed (" + std::to_string(got) + " of " +
                                                         std::to_string(f.bytes.size()) + " bytes)");
  }
  const uint64_t size = f.bytes.size();
  const char* b = f.bytes.data();
  if (std::memcmp(b, magic, std::min<uint64_t>(size, 8)) != 0)
    fail(Kind::BadMagic, label, "bad magic bytes at offset 0 (expected \"" + std::string(magic, 8) + "\")");
  if (size < kFrameHeaderBytes)
    fail(Kind::Truncated, label, "truncated: file ends at byte " + std::to_string(size) + ", expected at least " +
                                     std::to_string(kFrameHeaderBytes) + " (the header)");
  uint64_t header_hash, length;
  std::memcpy(&f.version, b + 8, 4);
  std::memcpy(&f.flags, b + 12, 4);
  std::memcpy(&length, b + 16, 8);
  std::memcpy(&header_hash, b + 24, 8);
  if (XXH3_64bits(b, 24) != header_hash) fail(Kind::Corrupt, label, "corrupt: header checksum mismatch");
  if (f.version < min_version || f.version > max_version)
    fail(Kind::UnsupportedVersion, label,
         "format version " + std::to_string(f.version) + ", this build reads version" +
             (min_version == max_version ? " " + std::to_string(max_version)
                                         : "s " + std::to_string(min_version) + " to " + std::to_string(max_version)));
  if (length < kFrameHeaderBytes + kFrameTrailerBytes)
    fail(Kind::Corrupt, label, "corrupt: header states a length of " + std::to_string(length) + " bytes");
  if (size < length)
    fail(Kind::Truncated, label, "truncated: file ends at byte " + std::to_string(size) + ", expected " +
                                     std::to_string(length) + " (the header's length)");
  if (size > length)
    fail(Kind::Corrupt, label, "corrupt: file has " + std::to_string(size) + " bytes, its header says " +
                                   std::to_string(length) + " (trailing bytes)");
  uint64_t stored;
  std::memcpy(&stored, b + length - kFrameTrailerBytes, 8);
  const uint64_t computed = XXH3_64bits(b, length - kFrameTrailerBytes);
  if (stored != computed)
    fail(Kind::Corrupt, label, "corrupt: checksum mismatch (stored " + hex64(stored) + ", computed " + hex64(computed) + ")");
  return f;
}

bool file_has_magic(const std::string& path, const char (&magic)[9]) {
  std::FILE* fp = std::fopen(path.c_str(), "rb");
  if (!fp) return false;
  char head[8];
  const size_t got = std::fread(head, 1, 8, fp);
  std::fclose(fp);
  return got == 8 && std::memcmp(head, magic, 8) == 0;
}

// --- ByteReader ---

ByteReader::ByteReader(const char* data, uint64_t begin, uint64_t end, std::string label)
    : data_(data), pos_(begin), end_(end), label_(std::move(label)) {}

void ByteReader::fail(const std::string& what) const { io::fail(Kind::Corrupt, label_, "corrupt: " + what); }

const char* ByteReader::take(uint64_t n, const std::string& what) {
  if (n > end_ - pos_)
    fail(what + " overruns its section (needs " + std::to_string(n) + " bytes at offset " + std::to_string(pos_) + ", " +
         std::to_string(end_ - pos_) + " left)");
  const char* p = data_ + pos_;
  pos_ += n;
  return p;
}

void ByteReader::read(void* dst, uint64_t n, const std::string& what) {
  const char* p = take(n, what);
  if (n) std::memcpy(dst, p, n);
}

namespace {
// One value of a fixed-size type, little endian as the host stores it (the static_assert above).
template <class V>
V read_value(ByteReader& r, const std::string& what) {
  V v;
  r.read(&v, sizeof v, what);
  return v;
}
}  // namespace

uint8_t ByteReader::u8(const std::string& what) { return read_value<uint8_t>(*this, what); }
uint32_t ByteReader::u32(const std::string& what) { return read_value<uint32_t>(*this, what); }
uint64_t ByteReader::u64(const std::string& what) { return read_value<uint64_t>(*this, what); }
int64_t ByteReader::i64(const std::string& what) { return read_value<int64_t>(*this, what); }
double ByteReader::f64(const std::string& what) { return read_value<double>(*this, what); }
std::string ByteReader::str(const std::string& what) {
  const uint32_t n = u32(what + " length");
  const char* p = take(n, what);
  return std::string(p, n);
}

ByteReader ByteReader::sub(uint64_t n, const std::string& what) {
  const uint64_t begin = pos_;
  take(n, what);
  return ByteReader(data_, begin, begin + n, label_);
}

// --- sections ---

uint32_t section_tag(const char (&name)[5]) {
  uint32_t t;
  std::memcpy(&t, name, 4);
  return t;
}

std::string section_tag_name(uint32_t t) {
  char s[5] = {0};
  std::memcpy(s, &t, 4);
  for (int i = 0; i < 4; ++i)
    if (s[i] < 32 || s[i] > 126) s[i] = '?';
  return s;
}

void write_section(ByteSink& out, uint32_t tag, const std::function<void(ByteSink&)>& payload) {
  CountingSink count;
  payload(count);
  out.u32(tag);
  out.u64(count.count);
  payload(out);
}

Section next_section(ByteReader& body) {
  const uint32_t tag = body.u32("section tag");
  const uint64_t len = body.u64("section " + section_tag_name(tag) + " length");
  const uint64_t offset = body.pos();
  if (len > body.remaining())
    body.fail("section " + section_tag_name(tag) + " (" + std::to_string(len) + " bytes at offset " +
              std::to_string(offset) + ") overruns the file");
  ByteReader payload = body.sub(len, "section " + section_tag_name(tag));
  return Section{tag, offset, payload};
}

}  // namespace mf::io
