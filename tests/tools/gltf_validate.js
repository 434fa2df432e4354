// Runs Khronos' glTF-Validator (npm `gltf-validator`) on one file and prints its JSON
// report. tests/gltf.rs calls it; .ci/run installs the module into target/npm.
const fs = require('fs');
const validator = require('gltf-validator');
const path = process.argv[2];
const data = new Uint8Array(fs.readFileSync(path));
validator.validateBytes(data, {
  uri: path,
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    const p = require('path').join(require('path').dirname(path), decodeURIComponent(uri));
    fs.readFile(p, (err, d) => err ? reject(err.toString()) : resolve(new Uint8Array(d)));
  }),
}).then((report) => {
  console.log(JSON.stringify(report, null, 1));
}).catch((e) => { console.error('validation failed: ' + e); process.exit(2); });
