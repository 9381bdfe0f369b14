// validate.mjs FILE.gltf...: runs the Khronos glTF-Validator (the npm package gltf-validator,
// a library without a command line) on each file, loading external resources relative to
// the file. Prints each report's summary and its errors; exits 1 when any file has an error,
// 2 when the validator cannot be loaded. GLTF_VALIDATOR may name the package's directory
// (default: tools/node_modules/gltf-validator under the repository root).
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const pkg = process.env.GLTF_VALIDATOR ||
	path.resolve(here, '..', '..', 'tools', 'node_modules', 'gltf-validator');
let validator;
try {
	validator = createRequire(import.meta.url)(pkg);
} catch (e) {
	console.error(`validate: cannot load gltf-validator from ${pkg}: ${e.message}`);
	process.exit(2);
}

const files = process.argv.slice(2);
if (files.length === 0) {
	console.error('usage: node validate.mjs FILE.gltf...');
	process.exit(2);
}
let failed = 0;
for (const file of files) {
	const full = path.resolve(file);
	let report;
	try {
		report = await validator.validateBytes(new Uint8Array(fs.readFileSync(full)), {
			uri: path.basename(full),
			maxIssues: 100,
			externalResourceFunction: (uri) => new Promise((resolve, reject) => {
				const p = path.resolve(path.dirname(full), decodeURIComponent(uri));
				fs.readFile(p, (err, data) => err ? reject(err.toString()) : resolve(new Uint8Array(data)));
			}),
		});
	} catch (e) {
		console.log(`${file}: validator failed: ${e}`);
		failed++;
		continue;
	}
	const s = report.issues;
	console.log(`${file}: ${s.numErrors} errors, ${s.numWarnings} warnings, ${s.numInfos} infos, ${s.numHints} hints` +
		` (glTF-Validator ${report.validatorVersion}; ${(report.info && report.info.resources || []).length} resources)`);
	for (const m of s.messages) {
		const sev = ['error', 'warning', 'info', 'hint'][m.severity] || m.severity;
		console.log(`  ${sev}: ${m.code} at ${m.pointer || '-'}: ${m.message}`);
	}
	if (s.numErrors > 0)
		failed++;
}
process.exit(failed ? 1 : 0);
