/* main.c: runs the firmware tests, replays the fuzz corpus through the codec, and prints
 * the closing "N passed, N failed". */
#include <dirent.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fwtest.h"

int fw_passed, fw_failed, fw_cur_failed;

void fw_fail(const char *file, int line, const char *what)
{
	printf("  %s:%d: check failed: %s\n", file, line, what);
	fw_cur_failed = 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Each corpus file is one test: the fuzz entry point aborts on any property it breaks. */
static void replay_corpus(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d) {
		printf("FAIL corpus: cannot open %s\n", dir);
		fw_failed++;
		return;
	}
	struct dirent *e;
	int n = 0;
	while ((e = readdir(d))) {
		if (e->d_name[0] == '.')
			continue;
		char path[4096];
		snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
		FILE *f = fopen(path, "rb");
		if (!f) {
			printf("FAIL corpus %s: cannot open\n", e->d_name);
			fw_failed++;
			continue;
		}
		static uint8_t buf[1 << 16];
		size_t k = fread(buf, 1, sizeof buf, f);
		fclose(f);
		LLVMFuzzerTestOneInput(buf, k);
		n++;
	}
	closedir(d);
	printf("ok   corpus replay (%d files)\n", n);
	fw_passed += n;
}

int main(int argc, char **argv)
{
	const char *corpus = NULL, *sim = NULL;
	for (int i = 1; i + 1 < argc; i += 2) {
		if (!strcmp(argv[i], "--corpus"))
			corpus = argv[i + 1];
		else if (!strcmp(argv[i], "--sim"))
			sim = argv[i + 1];
	}
	setvbuf(stdout, NULL, _IOLBF, 0);
	codec_tests();
	core_tests();
	if (sim)
		sim_tests(sim);
	if (corpus)
		replay_corpus(corpus);
	printf("%d passed, %d failed\n", fw_passed, fw_failed);
	return fw_failed ? 1 : 0;
}
