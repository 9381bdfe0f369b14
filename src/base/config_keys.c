/* config_keys.c: the schema of every configuration key, its type, default and one-line doc.
 * config/swatchd.conf documents the same keys (a unit test keeps the two in step). */
#include "base/config.h"

#define S(n, d, h) { n, CFG_STR, d, 0, 0, NULL, h, 0 }
#define P(n, d, h) { n, CFG_STR, d, 0, 0, NULL, h, 1 }
#define E(n, d, c, h) { n, CFG_STR, d, 0, 0, c, h, 0 }
#define I(n, d, lo, hi, h) { n, CFG_INT, d, lo, hi, NULL, h, 0 }
#define D(n, d, lo, hi, h) { n, CFG_DBL, d, lo, hi, NULL, h, 0 }
#define B(n, d, h) { n, CFG_BOOL, d, 0, 0, NULL, h, 0 }
#define M(n, d, h) { n, CFG_MODE, d, 0, 0, NULL, h, 0 }

const struct cfg_key cfg_keys[] = {
	/* [daemon] */
	E("daemon.log_level", "info", "error|warn|info|debug", "log verbosity"),
	P("daemon.state_dir", "/var/lib/swatchd", "state: current calibration, libgphoto2's settings (HOME)"),

	/* [socket] */
	P("socket.path", "/run/swatchd/swatchd.sock", "Unix socket clients connect to (ignored under socket activation)"),
	M("socket.mode", "0660", "file mode of the socket"),
	S("socket.group", "", "group owning the socket; empty keeps the daemon's group"),
	S("socket.allow_users", "", "comma-separated user names or uids allowed to connect; empty allows all that can open the socket"),
	S("socket.allow_groups", "", "comma-separated group names or gids allowed to connect (either list admits)"),
	I("socket.max_clients", "64", 1, 4096, "clients connected at once; more are refused"),
	I("socket.max_line", "65536", 256, 1048576, "longest request line in bytes"),
	I("socket.max_queue", "1048576", 4096, 268435456, "bytes queued to one client before it is dropped"),

	/* [scan] */
	P("scan.dir", "/var/lib/swatchd/scans", "folder holding one sub-folder per scan"),
	I("scan.settle_ms", "150", 0, 60000, "wait after switching a light before the shutter fires"),
	B("scan.dark_frame", "true", "shoot a frame with every light off and subtract it"),
	B("scan.check_space", "true", "before a scan, refuse it when scan.dir has no room for its frames and maps (the camera's frame size, gphoto2's: its imagesize or last capture; maps uncompressed)"),
	B("scan.check_frames", "true", "check each frame after download, while the next is shot (light fired, not saturated, camera still)"),
	D("scan.check_min_gain", "1.05", 1.0, 100.0, "a lit frame must be this many times brighter than the dark frame"),
	D("scan.check_max_saturated", "0.25", 0.0, 1.0, "largest fraction of saturated pixels in a frame"),
	D("scan.check_max_shift_px", "4.0", 0.0, 1000.0, "largest apparent shift in pixels of a light frame from the last, of a backdrop frame from the lights' sum or the first backdrop (light alone: up to about 1.5)"),
	B("scan.preflight", "false", "a test shot under light 0 before each scan, which is refused when the exposure would clip the swatch (swatchctl test-shot)"),
	D("scan.preflight_max_clipped", "0.005", 0.0, 1.0, "largest fraction of the swatch's pixels at full scale, in any channel, the pre-flight test shot accepts"),
	B("scan.solve", "true", "run the solver when capture ends"),
	B("scan.check_relight", "false", "after the solve, the leave-one-light-out relighting check into the scan's check folder, shown per light on the results page (some 12 solves: off by default)"),
	E("scan.backdrop", "operator", "operator|backlight", "how backdrops are swapped for perforated fabric, operator (a black then a white card, every front light on) or backlight (the front lights off, the panel off then on)"),
	B("scan.clean_frames", "false", "also shoot each backdrop without the swatch (perforated scans)"),
	B("scan.perforated", "false", "scans are of perforated fabric unless a request says otherwise (the button's scans)"),
	B("scan.sphere", "false", "the chrome sphere lies in every scan: solve from it, not from the stored calibration"),

	/* [rig] */
	S("rig.name", "rig", "a name for this rig, shown in status"),
	P("rig.trace", "", "append one line per light change and capture to this file (tests)"),
	B("rig.trace_times", "false", "end each rig.trace line in t=SECONDS (monotonic) and add a downloaded line per capture (benchmarks)"),

	/* [lights] */
	E("lights.backend", "mock", "mock|gpiod|hidrelay|rigfw", "light controller"),
	I("lights.count", "6", 3, 32, "number of lights"),
	I("lights.backlight", "-1", -1, 31, "channel of the backdrop backlight, -1 for none"),
	S("lights.chip", "gpiochip0", "gpiod: chip by name, path or label"),
	S("lights.lines", "", "gpiod: line offsets of the lights, comma-separated, in light order"),
	I("lights.backlight_line", "-1", -1, 4096, "gpiod: line offset of the backlight relay, -1 for none"),
	B("lights.active_low", "false", "gpiod: relays switch on a low level"),
	S("lights.serial", "", "hidrelay: 5-character serial of the board; empty takes the only one"),
	S("lights.device", "", "rigfw: usb:VID:PID[:SERIAL] or unix:PATH (the simulator)"),
	I("lights.heartbeat_ms", "500", 50, 60000, "rigfw: heartbeat interval while a scan runs"),
	I("lights.timeout_ms", "1000", 10, 60000, "rigfw, hidrelay: reply timeout"),

	/* [camera] */
	E("camera.backend", "mock", "mock|gphoto2", "camera driver"),
	P("camera.replay", "", "mock: scan folder whose frames the mock camera returns"),
	I("camera.fail_at", "-1", -1, 1000000, "mock: the N-th capture of a scan (from 0) fails; -1 never"),
	I("camera.disconnect_at", "-1", -1, 1000000, "mock: the camera unplugs at the N-th capture; -1 never"),
	I("camera.corrupt_at", "-1", -1, 1000000, "mock: the N-th capture returns a corrupt file; -1 never"),
	I("camera.latency_ms", "0", 0, 600000, "mock: delay of each capture, before its download"),
	D("camera.transfer_mb_s", "0", 0, 100000, "mock: download speed in MB/s, as over a camera's USB link; 0 as fast as the file reads"),
	S("camera.model", "", "gphoto2: camera model, e.g. \"PTP/IP Camera\"; empty autodetects"),
	S("camera.port", "", "gphoto2: port, e.g. usb:001,004 or ptpip:127.0.0.1; empty autodetects"),
	S("camera.iso", "", "gphoto2: ISO to set; empty leaves it"),
	S("camera.shutterspeed", "", "gphoto2: shutter speed to set, e.g. 1/60; empty leaves it"),
	S("camera.aperture", "", "gphoto2: aperture (f-number) to set, e.g. 8; empty leaves it"),
	S("camera.imageformat", "", "gphoto2: image format to set, e.g. RAW; empty leaves it"),
	S("camera.whitebalance", "", "gphoto2: white balance to set, e.g. Daylight; empty leaves it"),
	D("camera.sensor_width_mm", "0", 0, 100, "sensor width, for focal length in pixels from EXIF; 0 unknown"),
	D("camera.focal_px", "0", 0, 1e6, "focal length in pixels when known; 0 takes it from EXIF or leaves it unknown"),
	I("camera.timeout_ms", "30000", 100, 600000, "gphoto2: longest wait for a capture to complete"),
	I("camera.quiet_ms", "1500", 0, 60000, "gphoto2: quiet period after the last new file of a capture"),
	I("camera.busy_retries", "5", 0, 100, "gphoto2: retries of a capture the camera answers Device Busy (backoff 100 ms, doubling to 2 s)"),

	/* [button] */
	E("button.backend", "none", "none|mock|gpiod", "scan button"),
	S("button.chip", "gpiochip0", "gpiod: chip of the button line"),
	I("button.line", "-1", -1, 4096, "gpiod: line offset of the button"),
	B("button.active_low", "true", "gpiod: the button pulls the line low when pressed"),
	E("button.bias", "as-is", "as-is|pull-up|pull-down|disable", "gpiod: bias of the button line (pull-up for a button to ground with no resistor)"),
	I("button.debounce_ms", "50", 0, 5000, "a press counts only after the line was quiet this long (bounce filter)"),
	P("button.fifo", "", "mock: a FIFO; each byte written to it is one press"),

	/* [solve] */
	D("solve.shadow", "0.1", 0.0, 1.0, "a sample below this fraction of the pixel's brightest is shadowed and rejected"),
	D("solve.saturation", "0.98", 0.0, 1.0, "a sample above this fraction of full scale is saturated and rejected"),
	B("solve.highlights", "true", "reject highlights: a sample brighter than the other lights' Lambertian fit predicts (a glint) is left out; a shiny swatch's normals from its colour's part orthogonal to white"),
	B("solve.lobe", "false", "fit a specular or sheen lobe and write it into the material files (off: on the rendered scenes it predicts held-out lights better than Lambert but on jersey-knit's JPEG, 0.05 dB worse)"),
	B("solve.flatten", "true", "remove low-frequency error from the normals"),
	D("solve.flatten_sigma", "0", 0, 10000, "Gaussian sigma in pixels for flattening; 0 chooses from the image and weave"),
	B("solve.flatten_albedo", "true", "divide low-frequency illumination out of the albedo"),
	B("solve.tile", "true", "make seamless tiles"),
	D("solve.tile_mm", "0", 0, 10000, "tile size in millimetres; 0 finds the repeat"),
	I("solve.tile_px", "0", 0, 100000, "tile size in pixels; 0 finds the repeat"),
	B("solve.raw_half", "false", "develop RAW frames at half size (a pixel a 2x2 Bayer quad, no demosaic): maps half as wide and high, mm_per_px doubled; pixel lengths (tile_px, flatten_sigma) stay full-frame"),
	D("solve.roughness", "0.8", 0.0, 1.0, "roughness written into the material files when no lobe is measured"),
	I("solve.threads", "0", 0, 256, "solver threads; 0 uses every core"),
	B("solve.preview", "true", "render preview.png after solving"),

	/* [export] */
	E("export.formats", "png", "png|png,exr", "files of each full-frame map: png (one compressed PNG each), or png,exr (a half-float EXR beside it); tiles are PNG only"),
	I("export.png_bits", "12", 8, 16, "significant bits of the 16-bit PNG maps (albedo, normal, height, alpha): 12 keeps each within 1/4095 of its range, far under a scan's noise; 16 keeps every bit"),

	/* [calibration] */
	P("calibration.file", "", "current calibration; empty is STATE_DIR/calib.json"),
	B("calibration.white_card", "false", "the rig has a white card: calibrate also shoots it (a flat field) after the sphere"),
	D("calibration.bead_diameter_mm", "0", 0, 1000, "the chrome bead's diameter (mm), for its place in 3D; with two beads in view (a matched pair) both have it; 0: each bead rests on the swatch's plane (then they may differ)"),
	D("calibration.light_distance_mm", "0", 0, 100000, "each lamp's distance from the swatch centre (mm); 0: found from the shading of the white card or the swatch"),

	{ 0 }
};
