/* gen-conf-keys.c: prints the KEYS section of swatchd.conf(5) in roff from the config schema
 * (src/base/config_keys.c), one subsection per [section], so the page cannot drift from the
 * keys swatchd accepts. Built and spliced into swatchd.conf.5 by gen-conf-keys.sh. */
#include <stdio.h>
#include <string.h>

#include "base/config.h"

/* Writes s as roff text: backslashes and minus signs escaped, and a leading control
 * character made literal. */
static void roff(const char *s)
{
	if (*s == '.' || *s == '\'')
		fputs("\\&", stdout);
	for (; *s; s++) {
		if (*s == '\\')
			fputs("\\e", stdout);
		else if (*s == '-')
			fputs("\\-", stdout);
		else
			putchar(*s);
	}
}

static void type_line(const struct cfg_key *k)
{
	switch (k->type) {
	case CFG_STR:
		if (k->choices) {
			char buf[256];
			snprintf(buf, sizeof buf, "%s", k->choices);
			fputs("One of", stdout);
			for (char *save, *c = strtok_r(buf, "|", &save); c; c = strtok_r(NULL, "|", &save)) {
				fputs(c == buf ? " \\fB" : ", \\fB", stdout);
				roff(c);
				fputs("\\fR", stdout);
			}
		} else {
			fputs("String", stdout);
		}
		break;
	case CFG_INT:
		if (k->min < k->max)
			printf("Integer, %s%.0f to %.0f", k->min < 0 ? "\\-" : "", k->min < 0 ? -k->min : k->min, k->max);
		else
			fputs("Integer", stdout);
		break;
	case CFG_DBL:
		if (k->min < k->max)
			printf("Number, %s%g to %g", k->min < 0 ? "\\-" : "", k->min < 0 ? -k->min : k->min, k->max);
		else
			fputs("Number", stdout);
		break;
	case CFG_BOOL:
		fputs("Boolean", stdout);
		break;
	case CFG_MODE:
		fputs("Octal file mode", stdout);
		break;
	}
	if (*k->def) {
		fputs("; default \\fB", stdout);
		roff(k->def);
		fputs("\\fR.", stdout);
	} else {
		fputs("; empty by default.", stdout);
	}
	putchar('\n');
}

int main(void)
{
	char section[64] = "";
	for (const struct cfg_key *k = cfg_keys; k->name; k++) {
		const char *dot = strchr(k->name, '.');
		if (!dot || (size_t)(dot - k->name) >= sizeof section) {
			fprintf(stderr, "gen-conf-keys: bad key name '%s'\n", k->name);
			return 1;
		}
		if (strncmp(section, k->name, (size_t)(dot - k->name)) != 0 || section[dot - k->name]) {
			snprintf(section, sizeof section, "%.*s", (int)(dot - k->name), k->name);
			printf(".SS [%s]\n", section);
		}
		fputs(".TP\n.B ", stdout);
		roff(dot + 1);
		putchar('\n');
		type_line(k);
		fputs(".br\n", stdout);
		/* The schema's doc lines are lower-case fragments, some led by the backends they
		 * apply to ("gpiod: ...", "rigfw, hidrelay: ..."): a lead stays as it is, in italics;
		 * other lines become sentences. */
		char help[512];
		snprintf(help, sizeof help, "%s", k->help);
		char *text = help;
		char *colon = strstr(help, ": ");
		if (colon && strspn(help, "abcdefghijklmnopqrstuvwxyz0123456789, ") == (size_t)(colon - help)) {
			*colon = 0;
			fputs("\\fI", stdout);
			roff(help);
			fputs(":\\fR ", stdout);
			text = colon + 2;
		}
		if (text == help && text[0] >= 'a' && text[0] <= 'z')
			text[0] = (char)(text[0] - 'a' + 'A');
		roff(text);
		size_t n = strlen(text);
		if (n && text[n - 1] != '.')
			putchar('.');
		putchar('\n');
	}
	return 0;
}
