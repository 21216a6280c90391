// The operator event stream of one mission, with resume (?after=) and reconnection with backoff.

import { socketUrl } from "./api.js";

const CLOSE_UNAUTHORIZED = 4401;
const CLOSE_NO_MISSION = 4404;
const FIRST_DELAY_MS = 500;
const MAX_DELAY_MS = 10_000;

/** Connection states, shown to the operator. */
export const StreamState = Object.freeze({
  CONNECTING: "connecting",
  LIVE: "live",
  WAITING: "reconnecting",
  UNAUTHORIZED: "unauthorized",
  CLOSED: "closed",
});

/**
 * new MissionEvents(id, {onEvent, onState}).open(); .close() ends it for good.
 * onEvent(event) gets every event once: after a reconnect the stream resumes after the last
 * stored event it delivered. onState(state, detail) reports the connection, e.g.
 * ("reconnecting", {delayMs}) or ("unauthorized", {}).
 */
export class MissionEvents {
  constructor(missionId, { onEvent, onState }) {
    this.missionId = missionId;
    this.onEvent = onEvent;
    this.onState = onState ?? (() => {});
    this.lastEventId = 0;
    this.delayMs = FIRST_DELAY_MS;
    this.socket = null;
    this.timer = null;
    this.closed = false;
  }

  open() {
    if (this.closed) return;
    clearTimeout(this.timer);
    this.onState(StreamState.CONNECTING, {});
    const url = socketUrl(`/api/missions/${this.missionId}/events`, { after: this.lastEventId });
    const socket = new WebSocket(url);
    this.socket = socket;
    socket.addEventListener("open", () => {
      this.delayMs = FIRST_DELAY_MS;
      this.onState(StreamState.LIVE, {});
    });
    socket.addEventListener("message", (message) => this.deliver(message.data));
    socket.addEventListener("close", (event) => this.closedBy(socket, event));
  }

  deliver(text) {
    let event;
    try {
      event = JSON.parse(text);
    } catch {
      return;
    }
    if (event.id !== undefined && event.id !== null) {
      if (event.id <= this.lastEventId) return;
      this.lastEventId = event.id;
    }
    this.onEvent(event);
  }

  closedBy(socket, event) {
    if (socket !== this.socket || this.closed) return;
    this.socket = null;
    if (event.code === CLOSE_UNAUTHORIZED) {
      this.onState(StreamState.UNAUTHORIZED, { reason: event.reason });
      return;
    }
    if (event.code === CLOSE_NO_MISSION) {
      this.closed = true;
      this.onState(StreamState.CLOSED, { reason: event.reason });
      return;
    }
    const delayMs = this.delayMs;
    this.delayMs = Math.min(MAX_DELAY_MS, this.delayMs * 2);
    this.onState(StreamState.WAITING, { delayMs, reason: event.reason });
    this.timer = setTimeout(() => this.open(), delayMs);
  }

  /** Reconnect now (e.g. after a new API key was entered). */
  retry() {
    this.delayMs = FIRST_DELAY_MS;
    if (this.socket) this.socket.close();
    else this.open();
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    if (this.socket) this.socket.close(1000, "operator left the mission");
    this.socket = null;
    this.onState(StreamState.CLOSED, {});
  }
}
