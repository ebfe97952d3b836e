// The droplet viewer page: connects to /ws, draws the streamed particles and the box,
// and sends the controls of the panel, the mouse and the keyboard. The pieces are in
// app.ts (state and wiring), view.ts, connection.ts, panel.ts, input.ts and testHooks.ts.
import { start } from './app';

start();
