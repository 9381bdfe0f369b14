/* plan.c: the shots of a scan, in order (seq_plan, sequencer.h). */
#include "capture/sequencer.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base/alloc.h"
#include "base/fs.h"
#include "base/json.h"
#include "base/log.h"

/* ---- plan ------------------------------------------------------------------------------ */

static struct seq_shot *add_shot(struct seq_shot *out, int *n, int max, enum frame_role role,
				 int light, enum backdrop bd, uint32_t mask, const char *prompt)
{
	if (*n >= max)
		return NULL;
	struct seq_shot *s = &out[(*n)++];
	memset(s, 0, sizeof *s);
	s->role = role;
	s->light = light;
	s->bd = bd;
	s->mask = mask;
	s->prompt = prompt;
	if (role == ROLE_LIGHT)
		snprintf(s->name, sizeof s->name, "light-%d", light);
	else if (role == ROLE_DARK)
		snprintf(s->name, sizeof s->name, "dark");
	else
		snprintf(s->name, sizeof s->name, "%s-%s", scan_role_name(role), scan_backdrop_name(bd));
	return s;
}

int seq_plan(const struct seq_opts *o, const struct lights *l, struct seq_shot *out, int max,
	     struct sw_err *err)
{
	int n = 0;
	uint32_t front = l->count >= 32 ? 0xffffffffu : (1u << l->count) - 1;
	if (o->dark_frame)
		add_shot(out, &n, max, ROLE_DARK, -1, BACKDROP_NONE, 0, NULL);
	for (int k = 0; k < l->count; k++)
		add_shot(out, &n, max, ROLE_LIGHT, k, BACKDROP_NONE, 1u << k, NULL);
	if (o->kind == SEQ_CALIBRATE) {
		if (o->white_card)
			for (int k = 0; k < l->count; k++) {
				struct seq_shot *s = add_shot(out, &n, max, ROLE_LIGHT, k, BACKDROP_NONE,
							      1u << k, k == 0 ? "lay the white card where the swatch goes, then continue" : NULL);
				if (s)
					s->white_card = 1;
			}
		return n;
	}
	if (!o->perforated)
		return n;
	if (o->backlight) {
		if (l->backlight < 0)
			return sw_err_set(err, "scan.backdrop=backlight but the rig has no backlight channel (lights.backlight)");
		uint32_t back = 1u << l->backlight;
		/* the front lights off: the lit panel is emitted light behind the swatch, which
		 * casts no shadow of it; panel off is the dark frame */
		add_shot(out, &n, max, ROLE_BACKDROP, -1, BACKDROP_BLACK, 0, NULL);
		add_shot(out, &n, max, ROLE_BACKDROP, -1, BACKDROP_WHITE, back, NULL);
		if (o->clean_frames) {
			add_shot(out, &n, max, ROLE_CLEAN, -1, BACKDROP_BLACK, 0,
				 "take the swatch away, then continue");
			add_shot(out, &n, max, ROLE_CLEAN, -1, BACKDROP_WHITE, back, NULL);
		}
	} else {
		add_shot(out, &n, max, ROLE_BACKDROP, -1, BACKDROP_BLACK, front,
			 "put the black backdrop under the swatch, then continue");
		add_shot(out, &n, max, ROLE_BACKDROP, -1, BACKDROP_WHITE, front,
			 "put the white backdrop under the swatch, then continue");
		if (o->clean_frames) {
			add_shot(out, &n, max, ROLE_CLEAN, -1, BACKDROP_BLACK, front,
				 "take the swatch away and put the black backdrop back, then continue");
			add_shot(out, &n, max, ROLE_CLEAN, -1, BACKDROP_WHITE, front,
				 "put the white backdrop in, then continue");
		}
	}
	return n;
}
