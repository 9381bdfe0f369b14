/* replay.c: runs a libFuzzer target's entry point over files, without libFuzzer: the
 * regression run of `make check` (every kept input under tests/fuzz/corpus/NAME/ and
 * tests/fuzz/crashes/NAME/). Prints "N passed, 0 failed"; a crash ends the process. */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "base/fs.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int run_path(const char *path, int *count)
{
	struct stat st;
	if (stat(path, &st) < 0)
		return 0; /* an absent folder has nothing to replay */
	if (S_ISDIR(st.st_mode)) {
		DIR *d = opendir(path);
		if (!d)
			return -1;
		struct dirent *e;
		while ((e = readdir(d))) {
			if (e->d_name[0] == '.')
				continue;
			char sub[4096];
			snprintf(sub, sizeof sub, "%s/%s", path, e->d_name);
			if (run_path(sub, count)) {
				closedir(d);
				return -1;
			}
		}
		closedir(d);
		return 0;
	}
	char *buf;
	size_t len;
	struct sw_err err;
	if (sw_read_file(path, 64u << 20, &buf, &len, &err)) {
		fprintf(stderr, "%s\n", err.msg);
		return -1;
	}
	LLVMFuzzerTestOneInput((const uint8_t *)buf, len);
	free(buf);
	(*count)++;
	return 0;
}

int main(int argc, char **argv)
{
	int count = 0;
	for (int i = 1; i < argc; i++)
		if (run_path(argv[i], &count)) {
			printf("0 passed, 1 failed\n");
			return 1;
		}
	printf("%d passed, 0 failed\n", count);
	return 0;
}
