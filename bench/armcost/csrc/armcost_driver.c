/* deckmark's ARM cost driver: runs AprilTag 3 detection on a list of 8-bit PGM images.
 *
 *   armcost_driver [options] (-f NAME | -F FAMILY.txt) IMAGE.pgm...
 *     -d quad_decimate  -s quad_sigma  -r refine_edges(0/1)  -k decode_sharpening
 *     -t nthreads  -b bits_corrected  -m heap_cap_mb
 *   the quad threshold parameters (apriltag_quad_thresh_params):
 *     -c min_cluster_pixels  -n max_nmaxima  -a critical_angle_deg  -e max_line_fit_mse
 *     -w min_white_black_diff  -g deglitch(0/1)
 *   Options not given keep apriltag_detector_create's defaults. deckmark passes every one,
 *   so the ARM run is set up field for field as the host detector (bench/detect/apriltag.py).
 *
 * Counted segments (between armcost_segment_begin/_end): first the detector set-up (adding
 * the family, which builds its decode table), then one per image around
 * apriltag_detector_detect. Creating the detector and setting its fields are not counted.
 * Reading an image and printing detections stay outside, as a camera hands over a frame
 * buffer and consumes the result elsewhere.
 *
 * Prints one line per fact, so the Python side can parse it without a JSON library here:
 *   family NAME NCODES NBITS
 *   setup ok | setup nomem | setup error MESSAGE
 *   frame I NDET NQUADS      (NQUADS: the detector's nquads, candidate quads examined)
 *   det I INDEX HAMMING MARGIN CX CY X0 Y0 X1 Y1 X2 Y2 X3 Y3
 *   heap PEAK_BYTES CAP_BYTES
 * Exit status: 0 ok, 2 bad arguments or input, 3 decode table did not fit.
 */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "apriltag.h"
#include "common/image_u8.h"
#include "tag16h5.h"
#include "tag25h9.h"
#include "tag36h10.h"
#include "tag36h11.h"
#include "tagCircle21h7.h"
#include "tagCircle49h12.h"
#include "tagCustom48h12.h"
#include "tagStandard41h12.h"
#include "tagStandard52h13.h"

#include "armcost_markers.h"

struct builtin {
    const char *name;
    apriltag_family_t *(*create)(void);
};

static const struct builtin BUILTINS[] = {
    { "tag16h5", tag16h5_create },
    { "tag25h9", tag25h9_create },
    { "tag36h10", tag36h10_create },
    { "tag36h11", tag36h11_create },
    { "tagCircle21h7", tagCircle21h7_create },
    { "tagCircle49h12", tagCircle49h12_create },
    { "tagCustom48h12", tagCustom48h12_create },
    { "tagStandard41h12", tagStandard41h12_create },
    { "tagStandard52h13", tagStandard52h13_create },
};

static void die(int status, const char *what, const char *detail)
{
    fprintf(stderr, "armcost_driver: %s: %s\n", what, detail);
    fflush(stdout);
    exit(status);
}

static apriltag_family_t *builtin_family(const char *name)
{
    for (size_t i = 0; i < sizeof(BUILTINS) / sizeof(BUILTINS[0]); i++)
        if (strcmp(BUILTINS[i].name, name) == 0)
            return BUILTINS[i].create();
    die(2, "unknown built-in family", name);
    return NULL;
}

/* The family text deckmark writes (armcost.py: write_family_text):
 *   DMFAM1 NAME NCODES NBITS H WIDTH_AT_BORDER TOTAL_WIDTH REVERSED_BORDER
 *   then NBITS bit_x values, NBITS bit_y values, NCODES codes in hex. */
static apriltag_family_t *read_family_text(const char *path)
{
    FILE *f = fopen(path, "r");
    if (f == NULL)
        die(2, "cannot open family file", path);
    char magic[16], name[256];
    unsigned ncodes, nbits, h;
    int wab, tw, rev;
    if (fscanf(f, "%15s %255s %u %u %u %d %d %d", magic, name, &ncodes, &nbits, &h, &wab, &tw, &rev) != 8
        || strcmp(magic, "DMFAM1") != 0 || nbits == 0 || nbits > 64 || ncodes == 0 || ncodes >= 65536)
        die(2, "bad family file header (DMFAM1 NAME NCODES NBITS H WAB TW REV)", path);
    apriltag_family_t *fam = calloc(1, sizeof(apriltag_family_t));
    fam->ncodes = ncodes;
    fam->nbits = nbits;
    fam->h = h;
    fam->width_at_border = wab;
    fam->total_width = tw;
    fam->reversed_border = rev != 0;
    fam->name = strdup(name);
    fam->bit_x = calloc(nbits, sizeof(uint32_t));
    fam->bit_y = calloc(nbits, sizeof(uint32_t));
    fam->codes = calloc(ncodes, sizeof(uint64_t));
    for (unsigned i = 0; i < nbits; i++) {
        int v;
        if (fscanf(f, "%d", &v) != 1)
            die(2, "bad family file bit_x", path);
        fam->bit_x[i] = (uint32_t) v;
    }
    for (unsigned i = 0; i < nbits; i++) {
        int v;
        if (fscanf(f, "%d", &v) != 1)
            die(2, "bad family file bit_y", path);
        fam->bit_y[i] = (uint32_t) v;
    }
    for (unsigned i = 0; i < ncodes; i++) {
        unsigned long long c;
        if (fscanf(f, "%llx", &c) != 1)
            die(2, "bad family file codes", path);
        fam->codes[i] = c;
    }
    fclose(f);
    return fam;
}

/* Binary PGM (P5), maxval 255, no comments: deckmark writes these itself. */
static image_u8_t *read_pgm(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL)
        die(2, "cannot open image", path);
    char magic[3] = { 0 };
    int w, h, maxval;
    if (fscanf(f, "%2s %d %d %d", magic, &w, &h, &maxval) != 4 || strcmp(magic, "P5") != 0
        || maxval != 255 || w <= 0 || h <= 0)
        die(2, "not an 8-bit binary PGM (P5, maxval 255)", path);
    fgetc(f);
    image_u8_t *im = image_u8_create(w, h);
    for (int y = 0; y < h; y++)
        if (fread(&im->buf[y * im->stride], 1, w, f) != (size_t) w)
            die(2, "PGM shorter than its header says", path);
    fclose(f);
    return im;
}

/* Numbers are parsed strictly: a typo must not silently become 0 and change the run. */
static double parse_double(const char *opt, const char *v)
{
    char *end;
    errno = 0;
    double x = strtod(v, &end);
    if (errno != 0 || end == v || *end != '\0')
        die(2, opt, "expected a number");
    return x;
}

static int parse_int(const char *opt, const char *v)
{
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (errno != 0 || end == v || *end != '\0' || x < -2147483647L || x > 2147483647L)
        die(2, opt, "expected a whole number");
    return (int) x;
}

int main(int argc, char **argv)
{
    const char *family_name = NULL, *family_file = NULL;
    /* The family is compiled into the camera's program and the detector's fields are plain
     * stores: neither is counted. The detector is created first so that every option not
     * given keeps the library's own default. */
    apriltag_detector_t *td = apriltag_detector_create();
    int bits = 2;
    int i = 1;
    for (; i < argc && argv[i][0] == '-'; i += 2) {
        if (i + 1 >= argc)
            die(2, "option needs a value", argv[i]);
        if (argv[i][1] == '\0' || argv[i][2] != '\0')
            die(2, "unknown option", argv[i]);
        const char *o = argv[i], *v = argv[i + 1];
        double critical;
        switch (argv[i][1]) {
        case 'd': td->quad_decimate = (float) parse_double(o, v); break;
        case 's': td->quad_sigma = (float) parse_double(o, v); break;
        case 'r': td->refine_edges = parse_int(o, v) != 0; break;
        case 'k': td->decode_sharpening = parse_double(o, v); break;
        case 't': td->nthreads = parse_int(o, v); break;
        case 'b': bits = parse_int(o, v); break;
        case 'c': td->qtp.min_cluster_pixels = parse_int(o, v); break;
        case 'n': td->qtp.max_nmaxima = parse_int(o, v); break;
        case 'a':
            /* degrees, as the user gives it; converted as the host's math.radians does
             * (x * (pi / 180) in double), then the angle and its cosine stored as float */
            critical = parse_double(o, v) * (M_PI / 180.0);
            td->qtp.critical_rad = (float) critical;
            td->qtp.cos_critical_rad = (float) cos(critical);
            break;
        case 'e': td->qtp.max_line_fit_mse = (float) parse_double(o, v); break;
        case 'w': td->qtp.min_white_black_diff = parse_int(o, v); break;
        case 'g': td->qtp.deglitch = parse_int(o, v) != 0; break;
        case 'm': armcost_heap_cap = (size_t) (parse_double(o, v) * 1024.0 * 1024.0); break;
        case 'f': family_name = v; break;
        case 'F': family_file = v; break;
        default: die(2, "unknown option", argv[i]);
        }
    }
    if ((family_name == NULL) == (family_file == NULL))
        die(2, "arguments", "give exactly one of -f NAME or -F FILE");
    if (i >= argc)
        die(2, "arguments", "no images");
    if (td->quad_decimate < 1.0f || td->nthreads < 1 || bits < 0 || td->qtp.max_nmaxima < 1)
        die(2, "arguments", "expected decimate >= 1, nthreads >= 1, bits_corrected >= 0, max_nmaxima >= 1");

    apriltag_family_t *fam = family_file ? read_family_text(family_file) : builtin_family(family_name);
    /* Counted: building the decode table (the library sizes it by bits_corrected). */
    armcost_segment_begin();
    errno = 0;
    apriltag_detector_add_family_bits(td, fam, bits);
    armcost_segment_end();

    printf("family %s %u %u\n", fam->name, fam->ncodes, fam->nbits);
    if (errno == EINVAL) {
        printf("setup error bits_corrected beyond 3 is not supported\n");
        fflush(stdout);
        return 2;
    }
    if (fam->impl == NULL) {
        /* quick_decode_init could not allocate its table (the library only prints a debug
         * message and leaves impl NULL; detecting with it would crash) */
        printf("setup nomem\n");
        printf("heap %zu %zu\n", armcost_heap_peak, armcost_heap_cap);
        fflush(stdout);
        return 3;
    }
    printf("setup ok\n");

    for (int k = i; k < argc; k++) {
        image_u8_t *im = read_pgm(argv[k]);
        armcost_segment_begin();
        zarray_t *dets = apriltag_detector_detect(td, im);
        armcost_segment_end();
        int frame = k - i;
        printf("frame %d %d %u\n", frame, zarray_size(dets), td->nquads);
        for (int j = 0; j < zarray_size(dets); j++) {
            apriltag_detection_t *det;
            zarray_get(dets, j, &det);
            printf("det %d %d %d %.6f %.6f %.6f", frame, det->id, det->hamming, det->decision_margin,
                   det->c[0], det->c[1]);
            for (int c = 0; c < 4; c++)
                printf(" %.6f %.6f", det->p[c][0], det->p[c][1]);
            printf("\n");
        }
        apriltag_detections_destroy(dets);
        image_u8_destroy(im);
    }
    printf("heap %zu %zu\n", armcost_heap_peak, armcost_heap_cap);
    fflush(stdout);
    apriltag_detector_destroy(td);
    return 0;
}
