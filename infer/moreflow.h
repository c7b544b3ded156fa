/* moreflow.h -- the moreflow inference API (C99; C++ callers get the same functions as extern "C").
 *
 * Load a retargeter exported by `moreflow export-model RUN --out model.mfm`, query its
 * characters, feature layouts and conditions, and retarget one window of the input character's
 * motion FEATURE frames (kinematics/character/motion_features.h layout, de-normalised, frame-major: frame t
 * is `input_dim` floats) into the output character's feature frames, or a stream of frames.
 *
 * Conventions
 *  - Every function returns an mf_status; MF_OK is 0. On failure mf_last_error() returns a
 *    message naming the function, the file or argument and what was expected (per thread;
 *    valid until the next failing call on that thread).
 *  - Nothing allocates after mf_retargeter_open / mf_stream_create: a retarget call takes all
 *    scratch memory from one arena sized at load (mf_retargeter_memory reports it).
 *  - A retargeter is not thread-safe: use one per thread (open the file once per thread; with
 *    MF_OPEN_MMAP the weights pages are shared by the OS).
 *  - Conditions: the caller gives the condition's feature vector Phi (raw, not normalised, in
 *    the units of kinematics/character/conditions.h: e.g. root-vel = mean vx vy vz [m/s] and roll, pitch,
 *    yaw rates [rad/s]); "null" takes none. mf_retargeter_condition_dim gives its length.
 *  - Root trajectory: the output frames carry the root velocity / yaw-rate / height channels;
 *    integrating them into a world trajectory (and forward kinematics) is the caller's.
 */
#ifndef MOREFLOW_H
#define MOREFLOW_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(_WIN32)
#define MF_API
#else
#define MF_API __attribute__((visibility("default")))
#endif

#define MF_API_VERSION 1

typedef enum mf_status {
  MF_OK = 0,
  MF_ERR_ARGUMENT = 1,          /* a null pointer, a negative size, a bad option value */
  MF_ERR_IO = 2,                /* the file cannot be opened / read / mapped */
  MF_ERR_BAD_FILE = 3,          /* not a model file, wrong version, truncated, checksum mismatch */
  MF_ERR_LAYOUT = 4,            /* the caller's channel names do not match the model's layout */
  MF_ERR_UNKNOWN_CONDITION = 5, /* a condition name the model does not have */
  MF_ERR_FRAME_SIZE = 6,        /* wrong floats per frame, frame count or condition length */
  MF_ERR_UNSUPPORTED = 7,       /* e.g. reverse when the file holds the forward halves only */
  MF_ERR_NO_MEMORY = 8,
  MF_ERR_INTERNAL = 9
} mf_status;

typedef enum mf_side {
  MF_SOURCE = 0, /* the source character (forward input, reverse output) */
  MF_TARGET = 1,
  /* Not a side: makes the enum's range all of int32, so a bad value from a C caller is a defined
   * value the functions refuse (MF_ERR_ARGUMENT), not undefined behaviour in the C++ library. */
  MF_SIDE_INT32_MAX = 0x7fffffff
} mf_side;

/* mf_retargeter_open flags */
#define MF_OPEN_MMAP 1u /* map the file read-only instead of reading it (weights used in place) */

typedef struct mf_retargeter mf_retargeter;
typedef struct mf_stream mf_stream;

typedef struct mf_retarget_options {
  const char* condition; /* condition name; NULL or "null": the null condition */
  const float* phi;      /* [phi_dim] raw condition features (NULL for null) */
  int32_t phi_dim;
  float guidance;        /* classifier-free guidance gamma (1: the condition alone) */
  int32_t steps;         /* Euler steps of the sampler (16) */
  int32_t reverse;       /* 0: source -> target, 1: target -> source */
} mf_retarget_options;

/* The defaults: null condition, guidance 1, 16 steps, forward (the CLI's defaults). */
MF_API mf_retarget_options mf_retarget_options_default(void);

/* The message of the last failing call on this thread ("" when none). */
MF_API const char* mf_last_error(void);
/* "moreflow-infer <version>" */
MF_API const char* mf_version(void);

/* Loads and verifies (magic, version, size, xxHash64 checksum) a model file. threads >= 1
 * (1: single-threaded, the default; 0 is taken as 1). */
MF_API mf_status mf_retargeter_open(const char* path, int32_t threads, uint32_t flags, mf_retargeter** out);
MF_API void mf_retargeter_close(mf_retargeter* r); /* NULL is fine */

/* Character name of a side ("human", "small-humanoid"). */
MF_API mf_status mf_retargeter_character(const mf_retargeter* r, mf_side side, const char** name);
/* Feature width D of a side's frames and the name of channel i ("p.Spine.x", "v.vx", ...). */
MF_API mf_status mf_retargeter_feature_dim(const mf_retargeter* r, mf_side side, int32_t* dim);
MF_API mf_status mf_retargeter_channel_name(const mf_retargeter* r, mf_side side, int32_t channel, const char** name);
/* MF_ERR_LAYOUT naming the first difference when names[0..count) is not the side's layout. */
MF_API mf_status mf_retargeter_check_layout(const mf_retargeter* r, mf_side side, const char* const* names,
                                            int32_t count);
/* Frames per window (32), frames per second the model was trained at. */
MF_API mf_status mf_retargeter_window(const mf_retargeter* r, int32_t* frames, double* fps);
/* Whether the file holds the reverse direction's halves (target encoder, source decoder). */
MF_API mf_status mf_retargeter_has_reverse(const mf_retargeter* r, int32_t* has_reverse);
MF_API mf_status mf_retargeter_condition_count(const mf_retargeter* r, int32_t* count);
MF_API mf_status mf_retargeter_condition_name(const mf_retargeter* r, int32_t index, const char** name);
/* Length of the Phi vector of a condition when `input` is the input side (0 for null). */
MF_API mf_status mf_retargeter_condition_dim(const mf_retargeter* r, const char* condition, mf_side input,
                                             int32_t* dim);
/* Bytes held: the weights (0 when mapped: the mapping is file_bytes), the scratch arena, the file. */
MF_API mf_status mf_retargeter_memory(const mf_retargeter* r, int64_t* weight_bytes, int64_t* arena_bytes,
                                      int64_t* file_bytes);

/* One window: input [frames, frame_floats] (frames = the window, frame_floats = the input side's
 * D) -> output [frames, D_out] written to out (out_floats >= frames * D_out). codes_in /
 * codes_out (may be NULL) receive the tokens (frames / downsampling each). Allocates nothing. */
MF_API mf_status mf_retarget_window(mf_retargeter* r, const mf_retarget_options* options, const float* input,
                                    int32_t frames, int32_t frame_floats, float* out, int64_t out_floats,
                                    int32_t* codes_in, int32_t* codes_out);

/* One window as mf_retarget_window, with token stitching: held_codes [frames / downsampling]
 * holds output tokens (>= 0, e.g. the previous window's last ones) that the sampler keeps, -1
 * where it samples (NULL: none held). Chaining windows this way is what `moreflow retarget`'s
 * default stitching and mf_stream do. */
MF_API mf_status mf_retarget_window_held(mf_retargeter* r, const mf_retarget_options* options, const float* input,
                                         int32_t frames, int32_t frame_floats, float* out, int64_t out_floats,
                                         const int32_t* held_codes, int32_t* codes_in, int32_t* codes_out);

/* Streaming: frames are pushed in any number; every `stride` frames (0: window / 2) once a
 * window is full, the last window is retargeted and cross-faded into the pending output with
 * triangular weights min(t + 1, W - t), and the frames no later window covers are written to out.
 * When the stride is a whole number of tokens (the default is), windows are chained in token
 * space as `moreflow retarget` does by default (--stitch tokens): each window holds the previous
 * window's overlapping output tokens (mf_retarget_window_held); flush then runs windows on the
 * stride grid until the last frame is covered (frames past the end repeat the last) and writes
 * every pending frame, so the output equals the CLI's stitching of the same feature frames where
 * Phi is the same for every window (the null condition, or a condition whose Phi the CLI would
 * compute the same per window; the stream takes one Phi for all its windows).
 * Other strides retarget windows independently (--stitch crossfade): flush retargets a last
 * window aligned to the end of the stream (a stream shorter than a window is padded with its
 * last frame); frames already written are not revisited, so the output equals that stitching
 * except where the end-aligned window overlaps frames written before the flush. The options
 * (condition, phi) hold for the whole stream; phi is copied. */
MF_API mf_status mf_stream_create(mf_retargeter* r, const mf_retarget_options* options, int32_t stride,
                                  mf_stream** out);
MF_API void mf_stream_destroy(mf_stream* s);
/* out has room for out_capacity frames of D_out floats; at most `frames` + window frames are
 * written per call. *written receives the count. */
MF_API mf_status mf_stream_push(mf_stream* s, const float* frames, int32_t count, int32_t frame_floats, float* out,
                                int32_t out_capacity, int32_t* written);
MF_API mf_status mf_stream_flush(mf_stream* s, float* out, int32_t out_capacity, int32_t* written);
/* Starts a new stream with the same options (no allocation). */
MF_API mf_status mf_stream_reset(mf_stream* s);

#ifdef __cplusplus
}
#endif
#endif /* MOREFLOW_H */
