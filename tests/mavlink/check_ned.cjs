// Decodes the stream of test_mavlink's "VISION_SPEED_ESTIMATE is true NED" case with node-mavlink
// (an independent implementation) and checks each VISION_SPEED_ESTIMATE against the autopilot's
// yaw the fake autopilot flew: NED = Rz(yaw at the interval's middle) · body_R_camera · v_level;
// and that none was sent where the autopilot's yaw was not known. Usage: node check_ned.cjs DIR
'use strict';
const fs = require('fs');
const { Readable } = require('stream');
const { MavLinkPacketSplitter, MavLinkPacketParser, minimal, common } = require('node-mavlink');

const dir = process.argv[2];
const REG = { ...minimal.REGISTRY, ...common.REGISTRY };
const lines = fs.readFileSync(dir + '/ned_expected.csv', 'utf8').trim().split('\n');
const rows = lines.slice(1).map((l) => l.split(',').map(Number))
  .map(([t, vx, vy, vz, yaw, sent]) => ({ t, v: [vx, vy, vz], yaw, sent: sent === 1 }));
let failures = 0;
const fail = (msg) => { if (failures++ < 20) console.error('MISMATCH ' + msg); };
const Rz = (a) => [[Math.cos(a), -Math.sin(a), 0], [Math.sin(a), Math.cos(a), 0], [0, 0, 1]];
const mm = (A, B) => A.map((r) => [0, 1, 2].map((j) => r[0] * B[0][j] + r[1] * B[1][j] + r[2] * B[2][j]));
const mul = (A, v) => A.map((r) => r[0] * v[0] + r[1] * v[1] + r[2] * v[2]);
const body_R_camera = [[0, -1, 0], [1, 0, 0], [0, 0, 1]];  // image up = forward, image right = right

const vse = [];
const splitter = new MavLinkPacketSplitter();
Readable.from([fs.readFileSync(dir + '/ned.mav')]).pipe(splitter).pipe(new MavLinkPacketParser())
  .on('data', (p) => {
    const c = REG[p.header.msgid];
    if (!c) { fail('unknown message ' + p.header.msgid); return; }
    if (p.header.msgid === 103) vse.push(p.protocol.data(p.payload, c));
  })
  .on('end', () => {
    if (splitter.invalidPackages) fail(`${splitter.invalidPackages} CRC errors`);
    let matched = 0, turned = 0;
    for (const r of rows) {
      const us = r.t * 1e6;
      const m = vse.filter((s) => Math.abs(Number(s.usec) - us) < 1000);
      if (!r.sent) { if (m.length) fail(`t ${r.t}: sent without an autopilot yaw`); continue; }
      if (m.length !== 1) { fail(`t ${r.t}: ${m.length} messages`); continue; }
      const ned = mul(mm(Rz(r.yaw), body_R_camera), r.v);
      const s = m[0];
      for (const [i, a] of [[0, s.x], [1, s.y], [2, s.z]])
        if (!(Math.abs(a - ned[i]) < 1e-4)) fail(`t ${r.t}: NED[${i}] ${a} vs ${ned[i]} (autopilot yaw ${r.yaw})`);
      // The direction over ground follows the autopilot's yaw, not egoflow's own heading (1.234 rad).
      const course = Math.atan2(s.y, s.x), want = Math.atan2(ned[1], ned[0]);
      if (Math.abs(Math.atan2(Math.sin(course - want), Math.cos(course - want))) < 1e-3) turned++;
      matched++;
    }
    const expected = rows.filter((r) => r.sent).length;
    if (vse.length !== expected) fail(`${vse.length} VISION_SPEED_ESTIMATE, ${expected} expected`);
    if (turned !== matched || matched < 150) fail(`${turned} of ${matched} courses follow the autopilot's yaw`);
    console.log(`${vse.length} VISION_SPEED_ESTIMATE decoded by node-mavlink, ${rows.length - expected} withheld: ${failures ? failures + ' mismatches' : 'all NED by the autopilot\'s yaw'}`);
    process.exit(failures ? 1 : 0);
  });
