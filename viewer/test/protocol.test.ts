// The page against the protocol types generated from Rust (src/generated/protocol.ts).
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { GRAVITY_MODES } from '../src/protocol';

describe('gravity modes', () => {
  it('index.html has one button per gravity mode of the protocol', () => {
    const html = readFileSync(fileURLToPath(new URL('../index.html', import.meta.url)), 'utf8');
    const buttons = [...html.matchAll(/data-mode="([^"]*)"/g)].map((m) => m[1]);
    expect([...buttons].sort()).toEqual([...GRAVITY_MODES].sort());
  });

  it('are the Rust enum order: fixed, off, camera (the G key cycles through them)', () => {
    expect(GRAVITY_MODES).toEqual(['fixed', 'off', 'camera']);
    expect(Object.isFrozen(GRAVITY_MODES)).toBe(true);
  });
});
