// Real-reader check: the Khronos glTF validator (npm gltf-validator) reads each GLB weft wrote
// and must report no errors.
//
//     NODE_PATH=DIR/node_modules node tests/gltf_check.js BAKE/tablecloth.glb ...
const fs = require("fs");
const validator = require("gltf-validator");

(async () => {
  let failed = 0;
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)));
    const issues = report.issues;
    if (issues.numErrors > 0) {
      failed++;
      console.error(`${file}: ${issues.numErrors} errors`);
      for (const m of issues.messages.filter((m) => m.severity === 0)) {
        console.error(`  ${m.code} at ${m.pointer}: ${m.message}`);
      }
    } else {
      console.log(
        `gltf-validator ${report.validatorVersion}: ${file}: no errors (${issues.numWarnings} warnings, ${issues.numInfos} infos)`
      );
    }
  }
  process.exit(failed ? 1 : 0);
})();
