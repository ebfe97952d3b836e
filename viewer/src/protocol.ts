// JSON messages of the viewer WebSocket (docs/stream-format.md). The types are generated
// from the Rust ones (crates/droplet-view/src/protocol.rs) into generated/protocol.ts, by
// ts-rs; this file re-exports them with two shorthands for the page's code.
import type { BoxState } from './generated/protocol';

export * from './generated/protocol';

/** A vector [x, y, z], as the messages carry it. */
export type Vec3 = BoxState['center'];
/** A quaternion [x, y, z, w], as the messages carry it. */
export type Quat = BoxState['quaternion'];
