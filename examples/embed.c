/* embed.c -- retarget a window (or a clip, streamed) of feature frames with the moreflow C API.
 *
 *   embed MODEL.mfm INPUT.csv OUTPUT.csv [CONDITION [GUIDANCE [PHI ...]]]
 *
 * INPUT.csv: a header of the source character's channel names, then one frame per line
 * (de-normalised motion features, comma-separated); OUTPUT.csv the same for the target. A file of
 * exactly one window (32 frames) goes through mf_retarget_window, any other length through the
 * stream API. Numbers are written with %.9g, as `moreflow infer` writes them, so the two outputs
 * can be compared byte for byte. Build against the installed package:
 *   cc embed.c $(pkg-config --cflags --libs moreflow) -o embed
 * or with CMake: find_package(moreflow) and link moreflow::infer (examples/CMakeLists.txt).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <moreflow.h>

#define MAX_LINE (1 << 20)

static int die(const char* what) {
  fprintf(stderr, "embed: %s: %s\n", what, mf_last_error());
  return 1;
}

/* Splits a header line into names (in place); returns the count. */
static int split_names(char* line, char** names, int max) {
  int n = 0;
  char* p = line;
  while (n < max) {
    char* end = strchr(p, ',');
    names[n++] = p;
    if (!end) break;
    *end = '\0';
    p = end + 1;
  }
  return n;
}

int main(int argc, char** argv) {
  if (argc < 4) {
    fprintf(stderr, "usage: embed MODEL.mfm INPUT.csv OUTPUT.csv [CONDITION [GUIDANCE [PHI ...]]]\n");
    return 2;
  }
  mf_retargeter* r = NULL;
  if (mf_retargeter_open(argv[1], 1, MF_OPEN_MMAP, &r) != MF_OK) return die("open");

  FILE* in = fopen(argv[2], "r");
  if (!in) {
    fprintf(stderr, "embed: cannot open %s\n", argv[2]);
    return 1;
  }
  char* line = malloc(MAX_LINE);
  char* names[4096];
  if (!line || !fgets(line, MAX_LINE, in)) {
    fprintf(stderr, "embed: %s: no header line\n", argv[2]);
    return 1;
  }
  line[strcspn(line, "\r\n")] = '\0';
  const int din = split_names(line, names, 4096);
  if (mf_retargeter_check_layout(r, MF_SOURCE, (const char* const*)names, din) != MF_OK) return die(argv[2]);

  /* frames */
  size_t cap = 1024, n = 0;
  float* frames = malloc(cap * sizeof(float));
  char* row = malloc(MAX_LINE);
  int lineno = 1;
  while (fgets(row, MAX_LINE, in)) {
    ++lineno;
    if (row[0] == '\n' || row[0] == '\0') continue;
    char* p = row;
    for (int c = 0; c < din; ++c) {
      char* end = NULL;
      const float v = strtof(p, &end);
      if (end == p) {
        fprintf(stderr, "embed: %s line %d: value %d is not a number\n", argv[2], lineno, c + 1);
        return 1;
      }
      if (n == cap) frames = realloc(frames, (cap *= 2) * sizeof(float));
      frames[n++] = v;
      p = (*end == ',') ? end + 1 : end;
    }
  }
  fclose(in);
  const int T = (int)(n / (size_t)din);

  mf_retarget_options o = mf_retarget_options_default();
  float phi[64];
  if (argc > 4) o.condition = argv[4];
  if (argc > 5) o.guidance = strtof(argv[5], NULL);
  for (int i = 6; i < argc && i - 6 < 64; ++i) phi[i - 6] = strtof(argv[i], NULL);
  o.phi_dim = argc > 6 ? argc - 6 : 0;
  o.phi = o.phi_dim ? phi : NULL;

  int32_t W = 0, dout = 0;
  mf_retargeter_window(r, &W, NULL);
  mf_retargeter_feature_dim(r, MF_TARGET, &dout);
  float* out = malloc((size_t)(T + W) * (size_t)dout * sizeof(float));
  int32_t written = 0;
  if (T == W) {
    if (mf_retarget_window(r, &o, frames, T, din, out, (int64_t)T * dout, NULL, NULL) != MF_OK) return die("retarget");
    written = T;
  } else {
    mf_stream* s = NULL;
    int32_t k = 0;
    if (mf_stream_create(r, &o, 0, &s) != MF_OK) return die("stream");
    if (mf_stream_push(s, frames, T, din, out, T + W, &k) != MF_OK) return die("push");
    written = k;
    if (mf_stream_flush(s, out + (size_t)written * (size_t)dout, T + W - written, &k) != MF_OK) return die("flush");
    written += k;
    mf_stream_destroy(s);
  }

  FILE* f = fopen(argv[3], "w");
  if (!f) {
    fprintf(stderr, "embed: cannot create %s\n", argv[3]);
    return 1;
  }
  for (int32_t c = 0; c < dout; ++c) {
    const char* name = NULL;
    mf_retargeter_channel_name(r, MF_TARGET, c, &name);
    fprintf(f, "%s%s", c ? "," : "", name);
  }
  fprintf(f, "\n");
  for (int32_t t = 0; t < written; ++t) {
    for (int32_t c = 0; c < dout; ++c) fprintf(f, "%s%.9g", c ? "," : "", (double)out[(size_t)t * dout + c]);
    fprintf(f, "\n");
  }
  fclose(f);
  const char* src = NULL;
  const char* tgt = NULL;
  mf_retargeter_character(r, MF_SOURCE, &src);
  mf_retargeter_character(r, MF_TARGET, &tgt);
  printf("embed: %s -> %s, %d frames in, %d frames out\n", src, tgt, T, written);
  free(out);
  free(frames);
  free(row);
  free(line);
  mf_retargeter_close(r);
  return 0;
}
