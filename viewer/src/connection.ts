// The WebSocket to the server's /ws: reconnects a second after it closes, and sends
// controls as JSON text frames.
import type { Control } from './protocol';

/** What the connection reports to the page. */
export interface ConnectionEvents {
  /** The socket opened (`true`) or closed (`false`, a retry is scheduled). */
  status(connected: boolean): void;
  /** A binary frame (particle positions). */
  frame(data: ArrayBuffer): void;
  /** A JSON text message. */
  text(text: string): void;
}

export class Connection {
  private socket: WebSocket | null = null;

  constructor(
    private readonly url: string,
    private readonly events: ConnectionEvents,
  ) {}

  /** The page's /ws URL on the host that served it. */
  static urlFor(location: Location): string {
    return `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
  }

  /** Opens the socket (and reopens it whenever it closes). */
  connect() {
    const socket = new WebSocket(this.url);
    socket.binaryType = 'arraybuffer';
    this.socket = socket;
    socket.onopen = () => this.events.status(true);
    socket.onclose = () => {
      this.events.status(false);
      setTimeout(() => this.connect(), 1000);
    };
    socket.onmessage = (event) => {
      if (event.data instanceof ArrayBuffer) this.events.frame(event.data);
      else this.events.text(String(event.data));
    };
  }

  /** Sends a control if the socket is open; whether it was sent. */
  send(control: Control): boolean {
    if (this.socket && this.socket.readyState === WebSocket.OPEN) {
      this.socket.send(JSON.stringify(control));
      return true;
    }
    return false;
  }
}
