/*
 * One frame through libapriltag 3.4.5, in compiled code: detect, copy the detections out
 * as rows of doubles, free them.
 *
 * Why: done from Python, the copy costs 10-100 us a frame, most of it because the caches
 * are cold right after the detector has run over the image (bench/speed/detect_speed.py). Here it
 * is a loop over a few structs, and Python makes one call per frame.
 *
 * Nothing here links against libapriltag: the caller hands over the addresses of
 * apriltag_detector_detect and apriltag_detections_destroy (from the wheel's shared library,
 * through ctypes) in a context. The struct layouts are AprilTag 3.4.5's (apriltag.h,
 * common/zarray.h, common/matd.h, common/image_types.h); deckmark_frame_layout reports
 * them so that Python checks them against its own declarations before the first call.
 *
 * A frame's rows, DECKMARK_ROW_WORDS 8-byte words each: first a header, whose words 0-2 are
 * the detector's nedges, nsegments and nquads after this frame (int64; consecutive uint32_t
 * at ctx->counts_offset in apriltag_detector_t); then one deckmark_row per detection, in
 * deckmark's pixel convention (OpenCV's: pixel centres at integers; libapriltag puts them at
 * +0.5). Python reads the integers through an int64 view of the same memory, so that small
 * values come back as Python's cached small ints: every object made after the detector has
 * run costs a cache miss (bench/speed/detect_speed.py).
 */
#include <stddef.h>
#include <stdint.h>

typedef struct { size_t el_sz; int size; int alloc; char *data; } at_zarray;
typedef struct { unsigned int nrows, ncols; double *data; } at_matd;
typedef struct {
  void *family;
  int id;
  int hamming;
  float decision_margin;
  at_matd *H;
  double c[2];
  double p[4][2];
} at_detection;
typedef struct { int32_t width, height, stride; uint8_t *buf; } at_image_u8;

/* The slot is the family's index in ctx->families (-1 if it is not there); S * H is the
 * homography moved to deckmark's pixels, S = [[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]. */
typedef struct {
  int64_t slot;
  int64_t code_index;
  int64_t hamming;
  double decision_margin;
  double c[2];
  double p[8];
  double H[9];
} deckmark_row;

typedef at_zarray *(*at_detect_fn)(void *td, at_image_u8 *im);
typedef void (*at_destroy_fn)(at_zarray *detections);

#define DECKMARK_ROW_WORDS 23
#define DECKMARK_MAX_FAMILIES 64
#define PIXEL_OFFSET 0.5

/* Filled by Python once per detector; `pending` holds a frame's detections that did not fit. */
typedef struct {
  at_detect_fn detect;
  at_destroy_fn destroy;
  void *td;
  at_zarray *pending;
  int counts_offset;
  int nfamilies;
  void *families[DECKMARK_MAX_FAMILIES];
} deckmark_frame_ctx;

static void write_rows(const deckmark_frame_ctx *ctx, const at_zarray *za, deckmark_row *rows) {
  const double o = PIXEL_OFFSET;
  const uint32_t *counts = (const uint32_t *)((const char *)ctx->td + ctx->counts_offset);
  int64_t *header = (int64_t *)rows;
  for (int i = 0; i < DECKMARK_ROW_WORDS; i++) header[i] = i < 3 ? (int64_t)counts[i] : 0;
  at_detection *const *dets = (at_detection *const *)za->data;
  for (int k = 0; k < za->size; k++) {
    const at_detection *d = dets[k];
    deckmark_row *r = &rows[k + 1];
    r->slot = -1;
    for (int f = 0; f < ctx->nfamilies; f++)
      if (ctx->families[f] == d->family) r->slot = f;
    r->code_index = d->id;
    r->hamming = d->hamming;
    r->decision_margin = d->decision_margin;
    r->c[0] = d->c[0] - o;
    r->c[1] = d->c[1] - o;
    for (int i = 0; i < 4; i++) {
      r->p[2 * i] = d->p[i][0] - o;
      r->p[2 * i + 1] = d->p[i][1] - o;
    }
    const double *h = d->H->data;
    for (int j = 0; j < 3; j++) {
      r->H[j] = h[j] - o * h[6 + j];
      r->H[3 + j] = h[3 + j] - o * h[6 + j];
      r->H[6 + j] = h[6 + j];
    }
  }
}

/* Runs the detector on one 8-bit image. Returns the number of detections n, or -1 if the
 * library returned no array. If the header and n rows fit in capacity rows they are written
 * and the detections freed; otherwise nothing is written and the detections wait in
 * ctx->pending for deckmark_frame_read_pending (or deckmark_frame_drop_pending). */
int deckmark_frame_detect(deckmark_frame_ctx *ctx, int width, int height, int stride, uint8_t *buf,
                          deckmark_row *rows, int capacity) {
  at_image_u8 im = {width, height, stride, buf};
  at_zarray *za = ctx->detect(ctx->td, &im);
  if (!za) return -1;
  int n = za->size;
  if (n + 1 > capacity) {
    ctx->pending = za;
    return n;
  }
  write_rows(ctx, za, rows);
  ctx->destroy(za);
  return n;
}

/* Writes the header and rows of the pending detections and frees them if they fit in capacity
 * rows; returns their number, or -1 if none wait. */
int deckmark_frame_read_pending(deckmark_frame_ctx *ctx, deckmark_row *rows, int capacity) {
  at_zarray *za = ctx->pending;
  if (!za) return -1;
  int n = za->size;
  if (n + 1 > capacity) return n;
  write_rows(ctx, za, rows);
  ctx->destroy(za);
  ctx->pending = NULL;
  return n;
}

void deckmark_frame_drop_pending(deckmark_frame_ctx *ctx) {
  if (ctx->pending) ctx->destroy(ctx->pending);
  ctx->pending = NULL;
}

/* The sizes and offsets this file was compiled with, for Python to compare with its own. */
int deckmark_frame_layout(int64_t *out, int capacity) {
  const int64_t v[] = {
      sizeof(at_zarray), offsetof(at_zarray, size), offsetof(at_zarray, data),
      sizeof(at_matd), offsetof(at_matd, data),
      sizeof(at_detection), offsetof(at_detection, id), offsetof(at_detection, hamming),
      offsetof(at_detection, decision_margin), offsetof(at_detection, H), offsetof(at_detection, c),
      offsetof(at_detection, p),
      sizeof(at_image_u8), offsetof(at_image_u8, buf),
      sizeof(deckmark_frame_ctx), offsetof(deckmark_frame_ctx, td), offsetof(deckmark_frame_ctx, pending),
      offsetof(deckmark_frame_ctx, counts_offset), offsetof(deckmark_frame_ctx, nfamilies),
      offsetof(deckmark_frame_ctx, families),
      sizeof(deckmark_row), offsetof(deckmark_row, decision_margin), offsetof(deckmark_row, c),
      offsetof(deckmark_row, p), offsetof(deckmark_row, H), DECKMARK_ROW_WORDS, DECKMARK_MAX_FAMILIES,
  };
  const int n = (int)(sizeof v / sizeof v[0]);
  for (int i = 0; i < n && i < capacity; i++) out[i] = v[i];
  return n;
}
