// A Python pickle writer (protocol 3) for the one kind of document motion tools exchange as
// .pkl (GMR's robot motions): a dict from str keys to None, int, float, str, a list of str or a
// float64 NumPy array. pickle.load turns the file into that dict with real numpy.ndarray values
// (writeable, C order, dtype float64), as if NumPy had pickled them itself.
//
// The arrays use NumPy's own pickle path, the one numpy 1.x writes for protocols 2-4 and numpy 2.x
// still reads without a warning (numpy/core/multiarray.py keeps `_reconstruct` for old pickles):
//   numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')        REDUCE
//   BUILD with (1, shape, numpy.dtype('f8', False, True) BUILD (3, '<', None, None, None, -1, -1, 0),
//               False, <the C-order little-endian bytes>)
// These are the only three globals the file names (a restricted Unpickler can whitelist them).
// Opcodes: PROTO 3, EMPTY_DICT MARK ... SETITEMS, BINUNICODE, BININT1/BININT2/BININT/LONG1,
// BINFLOAT, NONE, EMPTY_LIST MARK ... APPENDS, GLOBAL, TUPLE1..3 / MARK ... TUPLE, EMPTY_TUPLE,
// SHORT_BINBYTES / BINBYTES, REDUCE, BUILD, NEWTRUE, NEWFALSE, STOP; no memo (nothing is shared),
// items batched as CPython does, so the bytes equal CPython's `Pickler(f, 3)` with `fast = True`
// (no memo) on the same dict under numpy 1.x (tested).
// Not here: reading pickles (that needs an interpreter's object model; Python does it).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace mf::kin {

class PickleDict {
 public:
  // Each adds one key, in order (pickle.load gives a dict in insertion order). Throws
  // std::invalid_argument ("PickleDict: ...") for a duplicate key, invalid UTF-8, negative dims
  // or an array over 4 GiB.
  void add_none(const std::string& key);
  void add_int(const std::string& key, int64_t value);
  void add_float(const std::string& key, double value);
  void add_string(const std::string& key, const std::string& value);
  void add_strings(const std::string& key, const std::vector<std::string>& values);  // a list of str
  // numpy.ndarray float64 of `shape` (C order, product of shape values); {} is a 0-d array.
  void add_array(const std::string& key, const double* data, const std::vector<int64_t>& shape);

  // The whole pickle: PROTO 3 ... STOP.
  std::string bytes() const;

 private:
  void add_key(const std::string& key);
  std::vector<std::string> keys_;
  std::string items_;  // key, value pairs (opcodes) in order
  std::vector<size_t> item_begin_;  // [keys] where each pair starts in items_
};

// Writes d.bytes() to `path` atomically (core/binary_io.h); throws FramedFileError naming it.
void write_pickle(const std::string& path, const PickleDict& d);

}  // namespace mf::kin
