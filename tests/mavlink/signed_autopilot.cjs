// MAVLink 2 signing checked by an independent implementation (node-mavlink's MavLinkProtocolV2.sign
// and MavLinkPacketSignature.matches, keys as Mission Planner makes them: SHA-256 of a passphrase).
//   node signed_autopilot.cjs make DIR PASSPHRASE    an autopilot's datagrams, signed, with attacks
//                                                      (DIR/autopilot.rec, DIR/expected.txt)
//   node signed_autopilot.cjs check DIR PASSPHRASE   egoflow's answer (DIR/egoflow.mav): every packet
//                                                      signed under the key, link id 7, timestamps
//                                                      increasing; VISION_SPEED_ESTIMATE turned by the
//                                                      genuine yaw only
//   node signed_autopilot.cjs stream FILE PASSPHRASE  a replay's stream: every packet signed under the
//                                                      key and under no other
// autopilot.rec: per datagram, u16 frame index, u8 source address (0: the autopilot's, 1: another),
// u16 length, the bytes.
'use strict';
const fs = require('fs');
const { Readable } = require('stream');
const { MavLinkProtocolV2, MavLinkPacketSignature, MavLinkPacketSplitter, MavLinkPacketParser, minimal, common } =
  require('node-mavlink');

const [mode, where, passphrase] = process.argv.slice(2);
const key = MavLinkPacketSignature.key(passphrase);
const wrongKey = MavLinkPacketSignature.key(passphrase + ' (not)');
const GENUINE_YAW = 1.0, FORGED_YAW = -2.0;
let failures = 0;
const fail = (msg) => { if (failures++ < 20) console.error('MISMATCH ' + msg); };

function make() {
  const ap = new MavLinkProtocolV2(1, 1, MavLinkProtocolV2.IFLAG_SIGNED);
  const unsignedAp = new MavLinkProtocolV2(1, 1);
  const records = [];
  let seq = 0, ms = Date.now() - 2000;  // signing timestamps: 1 ms apart, strictly increasing
  const add = (frame, source, buf) => records.push({ frame, source, buf });
  const signed = (msg, k = key, when = ++ms) => ap.sign(ap.serialize(msg, seq++ & 255), 0, k, when);
  const heartbeat = () => Object.assign(new minimal.Heartbeat(), { type: 2, autopilot: 12, systemStatus: 4, mavlinkVersion: 3 });
  const attitude = (frame, yaw, roll) => Object.assign(new common.Attitude(), { timeBootMs: 1000 + 33 * frame, roll, pitch: 0, yaw });
  const expected = { before_heartbeat: 0, unsigned: 0, bad_signature: 0, replayed: 0, too_far_ahead: 0, impostor: 0, other_address: 0 };
  add(0, 0, signed(attitude(0, FORGED_YAW, 0.3))); expected.before_heartbeat++;
  let kept = null;
  for (let f = 1; f < 90; ++f) {
    if (f % 10 === 1) add(f, 0, signed(heartbeat()));
    const a = signed(attitude(f, GENUINE_YAW, 0.02));
    if (f === 25) kept = a;
    add(f, 0, a);
    if (f === 20) { add(f, 0, unsignedAp.serialize(attitude(f, FORGED_YAW, 0.3), seq++ & 255)); expected.unsigned++; }
    if (f === 30) { add(f, 0, signed(attitude(f, FORGED_YAW, 0.3), wrongKey)); expected.bad_signature++; }
    if (f === 40) { add(f, 0, kept); expected.replayed++; }
    if (f === 50) {  // a second system with the autopilot's ids (and key) from another address
      add(f, 1, signed(heartbeat())); expected.impostor++;
      add(f, 1, signed(attitude(f, FORGED_YAW, 0.3))); expected.other_address++;
    }
    if (f === 60) { add(f, 0, signed(attitude(f, FORGED_YAW, 0.3), key, ms + 120000)); expected.too_far_ahead++; }
  }
  const parts = records.map(({ frame, source, buf }) => {
    const h = Buffer.alloc(5);
    h.writeUInt16LE(frame, 0);
    h.writeUInt8(source, 2);
    h.writeUInt16LE(buf.length, 3);
    return Buffer.concat([h, buf]);
  });
  fs.writeFileSync(where + '/autopilot.rec', Buffer.concat(parts));
  fs.writeFileSync(where + '/expected.txt', Object.entries(expected).map(([k, v]) => `${k} ${v}`).join('\n') + '\n');
  console.log(`${records.length} datagrams written, signed by node-mavlink`);
}

// Every packet of a stream: signed, matching the key and not another, timestamps increasing.
function readSigned(file, onPacket, onEnd) {
  const REG = { ...minimal.REGISTRY, ...common.REGISTRY };
  const splitter = new MavLinkPacketSplitter();
  let n = 0, last = -1;
  Readable.from([fs.readFileSync(file)]).pipe(splitter).pipe(new MavLinkPacketParser())
    .on('data', (p) => {
      n++;
      if (!(p.header.incompatibilityFlags & MavLinkProtocolV2.IFLAG_SIGNED) || !p.signature) { fail(`packet ${n}: not signed`); return; }
      if (!p.signature.matches(key)) fail(`packet ${n}: signature does not match the key`);
      if (p.signature.matches(wrongKey)) fail(`packet ${n}: signature matches another key`);
      if (p.signature.timestamp <= last) fail(`packet ${n}: timestamp ${p.signature.timestamp} after ${last}`);
      last = p.signature.timestamp;
      const c = REG[p.header.msgid];
      if (c) onPacket(p, p.protocol.data(p.payload, c));
    })
    .on('end', () => {
      if (splitter.invalidPackages) fail(`${splitter.invalidPackages} CRC errors`);
      if (n === 0) fail('no packets');
      onEnd(n);
    });
}

function check() {
  const Rz = (a, v) => [Math.cos(a) * v[0] - Math.sin(a) * v[1], Math.sin(a) * v[0] + Math.cos(a) * v[1], v[2]];
  const vb = [0.2, 0.5, 0.05];  // the test's level camera velocity (0.5, -0.2, 0.05) in body FRD
  const want = Rz(GENUINE_YAW, vb);
  let vse = 0;
  readSigned(where + '/egoflow.mav', (p, m) => {
    if (p.signature && p.signature.linkId !== 7) fail(`link id ${p.signature.linkId}`);
    if (p.header.msgid !== 103) return;
    vse++;
    const got = [m.x, m.y, m.z];
    for (let i = 0; i < 3; ++i) if (!(Math.abs(got[i] - want[i]) < 1e-5)) fail(`VISION_SPEED_ESTIMATE ${vse}: ${got} vs ${want}`);
  }, (n) => {
    if (vse < 80) fail(`${vse} VISION_SPEED_ESTIMATEs`);
    console.log(`${n} packets from egoflow verified by node-mavlink, ${vse} VISION_SPEED_ESTIMATEs on the genuine yaw: ` +
      (failures ? failures + ' mismatches' : 'all match'));
    process.exit(failures ? 1 : 0);
  });
}

function stream() {
  readSigned(where, () => {}, (n) => {
    console.log(`${n} packets verified by node-mavlink: ${failures ? failures + ' mismatches' : 'all signed under the key, none under another'}`);
    process.exit(failures ? 1 : 0);
  });
}

if (mode === 'make') make();
else if (mode === 'check') check();
else if (mode === 'stream') stream();
else { console.error('usage: signed_autopilot.cjs make|check DIR PASSPHRASE | stream FILE PASSPHRASE'); process.exit(2); }
