/* camfile.h: the files one capture gives (a JPEG, a RAW, both): what each is (its
 * extension from the mime type, the name or the first bytes), which one is the frame, the
 * names they are saved under in the scan folder, and decoding the frame. (camfile.c) */
#ifndef SW_CAMFILE_H
#define SW_CAMFILE_H

#include <jansson.h>
#include <stddef.h>

#include "base/err.h"
#include "capture/sequencer.h"
#include "img/img.h"
#include "rig/rig.h"

/* 1 when ext (with the dot, any case) is a camera RAW format LibRaw develops. */
int camfile_is_raw(const char *ext);

/* The extension a downloaded file is saved with (lower case, with the dot): from its mime
 * type when that names an image type, else from the camera's file name, else from its first
 * bytes; ".bin" when nothing tells. */
void camfile_ext(const struct cam_file *f, char *ext, size_t size);

/* How well a file serves as the frame: RAW 3, a 16-bit PNG or TIFF or an EXR (linear) 2,
 * anything else (JPEG, 8-bit PNG: sRGB) 1. */
int camfile_rank(const struct cam_file *f);

/* Picks the frame among a capture's files (RAW+JPEG: the RAW): the best ranked, the first
 * of equals. */
int camfile_primary(const struct cam_capture *c);

/* The name capture file i is saved under, relative to the scan folder: frames/STEM.ext for
 * the primary, frames/STEM-2.ext, -3... for the others in their order. */
void camfile_name(const struct seq_shot *shot, const struct cam_capture *c, int i, char *name, size_t size);

/* Writes the capture's files from index `from` on into dir/frames under their camfile_name
 * (those before are written already); *also gets a new array of the others' names, or NULL. */
int camfile_write(const char *dir, const struct seq_shot *shot, const struct cam_capture *c, int from,
		  json_t **also, struct sw_err *err);

/* Decodes the frame file f saved as rel in dir: from its bytes, or from the file for a RAW
 * (developed by LibRaw, at half size when raw_half: meta->raw and meta->half say so) or when
 * the bytes are gone. meta may be NULL. */
int camfile_decode(const char *dir, const char *rel, const struct cam_file *f, int raw_half, struct img *out,
		   struct img_meta *meta, struct sw_err *err);

#endif
