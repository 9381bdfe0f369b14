# firmware-proto: USB light-controller prototype (issue 8). Nothing built yet.
BUILD ?= build
all:
check:
	@echo "firmware-proto: 0 passed, 0 failed"
clean:
