// Decodes a MAVLink stream written by `egoflow replay --mavlink file:PATH` with node-mavlink (an
// independent implementation) and checks every message against the estimate CSV through the
// conversions docs/mavlink.md documents. Usage: node check_stream.cjs STREAM ESTIMATES_CSV [profile]
// Exit code 0 when everything matches; the first mismatches are printed.
'use strict';
const fs = require('fs');
const { Readable } = require('stream');
const { MavLinkPacketSplitter, MavLinkPacketParser, minimal, common } = require('node-mavlink');

const [stream, csvPath, profile = 'all'] = process.argv.slice(2);
const REG = { ...minimal.REGISTRY, ...common.REGISTRY };
const lines = fs.readFileSync(csvPath, 'utf8').trim().split('\n');
const head = lines[0].split(',');
const col = (name) => { const i = head.indexOf(name); if (i < 0) throw new Error('no column ' + name); return i; };
const rows = lines.slice(1).map((l) => l.split(',')).map((v) => ({
  t: +v[col('t_s')], vx: +v[col('vx_mps')], vy: +v[col('vy_mps')], vz: +v[col('vz_mps')], yr: +v[col('yaw_rate_rps')],
  yaw: +v[col('yaw_rad')], h: +v[col('height_m')], q: +v[col('quality')], valid: v[col('valid')] === '1',
  roll: +v[col('roll_rad')], pitch: +v[col('pitch_rad')],
}));

let failures = 0;
const fail = (msg) => { if (failures++ < 20) console.error('MISMATCH ' + msg); };
const near = (a, b, tol, what) => { if (!(Math.abs(a - b) <= tol)) fail(`${what}: ${a} vs ${b} (tol ${tol})`); };

// The documented conversions, written out again here.
const mul = (A, v) => A.map((r) => r[0] * v[0] + r[1] * v[1] + r[2] * v[2]);
const T = (A) => [0, 1, 2].map((i) => [0, 1, 2].map((j) => A[j][i]));
const mm = (A, B) => A.map((r) => [0, 1, 2].map((j) => r[0] * B[0][j] + r[1] * B[1][j] + r[2] * B[2][j]));
const Rx = (a) => [[1, 0, 0], [0, Math.cos(a), -Math.sin(a)], [0, Math.sin(a), Math.cos(a)]];
const Ry = (a) => [[Math.cos(a), 0, Math.sin(a)], [0, 1, 0], [-Math.sin(a), 0, Math.cos(a)]];
const body_R_camera = [[0, -1, 0], [1, 0, 0], [0, 0, 1]];  // image up = forward, image right = right

const by = {};
let seqPrev = -1, seqJumps = 0, total = 0;
const splitter = new MavLinkPacketSplitter();
Readable.from([fs.readFileSync(stream)]).pipe(splitter).pipe(new MavLinkPacketParser())
  .on('data', (p) => {
    total++;
    if (p.protocol.constructor.NAME !== 'MAV_V2') fail('not MAVLink 2: ' + p.protocol.constructor.NAME);
    if (seqPrev >= 0 && p.header.seq !== ((seqPrev + 1) & 0xff)) seqJumps++;
    seqPrev = p.header.seq;
    if (p.header.compid !== 191) fail('component id ' + p.header.compid);
    const c = REG[p.header.msgid];
    if (!c) { fail('unknown message ' + p.header.msgid); return; }
    (by[p.header.msgid] = by[p.header.msgid] || []).push(p.protocol.data(p.payload, c));
  })
  .on('end', () => {
    const n = rows.length;
    if (splitter.invalidPackages) fail(`${splitter.invalidPackages} CRC errors`);
    if (splitter.unknownPackages) fail(`${splitter.unknownPackages} unknown packets`);
    if (seqJumps) fail(`${seqJumps} sequence jumps`);
    const px4 = profile !== 'ardupilot', ardu = profile !== 'px4';
    // No autopilot on a file link, so no autopilot yaw: VISION_SPEED_ESTIMATE (true NED) is withheld
    // (check_ned.cjs checks it against a turning autopilot).
    const want = { 106: px4 ? n : 0, 331: px4 ? n : 0, 100: ardu ? n : 0, 103: 0, 132: n };
    for (const id in want) if ((by[id] || []).length !== want[id]) fail(`message ${id}: ${(by[id] || []).length} sent, ${want[id]} expected`);
    const beats = (by[0] || []).length, span = rows[n - 1].t - rows[0].t;
    if (Math.abs(beats - (Math.floor(span) + 1)) > 1) fail(`${beats} heartbeats over ${span.toFixed(1)} s`);
    for (let k = 0; k < n; ++k) {
      const r = rows[k];
      const L = mm(Ry(r.pitch), Rx(r.roll));
      const vl = [r.vx, r.vy, r.vz];
      const vb = mul(mm(body_R_camera, T(L)), vl);
      const d = r.h / Math.max(0.1, Math.cos(r.roll) * Math.cos(r.pitch));
      const quality = r.valid ? Math.max(1, r.q) : 0;
      const tv = 2e-5 + 1e-6 * Math.abs(vb[0] + vb[1]);
      const usec = BigInt(Math.round(r.t * 1e6));
      if (px4) {
        const f = by[106][k], o = by[331][k];
        if (f.timeUsec !== usec || o.timeUsec !== usec) fail(`row ${k}: time ${f.timeUsec} vs ${usec}`);
        if (f.quality !== quality) fail(`row ${k}: quality ${f.quality} vs ${quality}`);
        near(f.distance, d, 2e-4, `row ${k} distance`);
        const dt = f.integrationTimeUs * 1e-6;
        if (k > 0) near(dt, r.t - rows[k - 1].t, 2e-6, `row ${k} integration time`);
        if (r.valid) {
          near(f.integratedX - f.integratedXgyro, -vb[1] * dt / d, 1e-5, `row ${k} translational flow x`);
          near(f.integratedY - f.integratedYgyro, vb[0] * dt / d, 1e-5, `row ${k} translational flow y`);
          near(o.vx, vb[0], tv, `row ${k} odometry vx`);
          near(o.vy, vb[1], tv, `row ${k} odometry vy`);
          near(o.vz, vb[2], tv, `row ${k} odometry vz`);
          near(o.yawspeed, r.yr, 2e-6, `row ${k} yawspeed`);
          if (o.frameId !== 20 || o.childFrameId !== 12 || o.estimatorType !== 3) fail(`row ${k}: odometry frames/type`);
          if (!Number.isNaN(o.x) || !Number.isNaN(o.q[0])) fail(`row ${k}: odometry position/orientation not NaN`);
        } else if (f.quality !== 0 || o.quality !== 0) fail(`row ${k}: invalid but quality ${f.quality}/${o.quality}`);
      }
      if (ardu) {
        const f = by[100][k];
        if (f.quality !== quality) fail(`row ${k}: OPTICAL_FLOW quality ${f.quality} vs ${quality}`);
        near(f.groundDistance, d, 2e-4, `row ${k} ground distance`);
        if (r.valid) {
          near(f.flowCompMX, vb[0], tv, `row ${k} flow_comp_m_x`);
          near(f.flowCompMY, vb[1], tv, `row ${k} flow_comp_m_y`);
          if (px4) {
            const g = by[106][k], dt = g.integrationTimeUs * 1e-6;
            near(f.flowRateX, g.integratedX / dt, 1e-4, `row ${k} flow_rate_x`);
            near(f.flowRateY, g.integratedY / dt, 1e-4, `row ${k} flow_rate_y`);
          }
        }
      }
      const ds = by[132][k];
      if (Math.abs(ds.currentDistance - d * 100) > 0.51) fail(`row ${k}: distance ${ds.currentDistance} cm vs ${d * 100}`);
      if (ds.orientation !== 25 || ds.signalQuality < 1) fail(`row ${k}: distance orientation/quality`);
    }
    console.log(`${total} messages decoded by node-mavlink, ${n} estimate rows, profile ${profile}: ${failures ? failures + ' mismatches' : 'all match'}`);
    process.exit(failures ? 1 : 0);
  });
