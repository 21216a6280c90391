// The API key dialog: opened on a 401 (or by the header button); the key is kept in the browser.

import { apiKey, forgetApiKey, keyAccepted, login, logout, saveApiKey } from "./api.js";
import { byId } from "./dom.js";

let pending = null;
let declined = false;

/** Whether the operator cancelled the dialog: it then stays closed until they open it. */
export function keyDeclined() {
  return declined;
}

/**
 * Ask for a key; resolves true when one was entered, false on cancel. After a cancel the
 * dialog does not open by itself again (the page shows a "this server needs a key" screen
 * instead); `{ force: true }` (the header button, that screen's button) opens it anyway.
 */
export function askForApiKey(message, { force = false } = {}) {
  if (declined && !force) return Promise.resolve(false);
  declined = false;
  const dialog = byId("key-dialog");
  byId("key-dialog-message").textContent = message
    ? `The server refused the request: ${message}. Enter the server's API key.`
    : "Enter the server's API key (VANTAGE_API_KEY).";
  if (!dialog.open) {
    // Only on opening: later 401s while it is open must not overwrite what is being typed.
    byId("key-input").value = apiKey() ?? "";
    byId("key-remember").checked = localStorage.getItem("vantage.apiKey") !== null;
    dialog.returnValue = "";
    dialog.showModal();
    byId("key-input").select();
  }
  if (!pending) {
    pending = new Promise((resolve) => {
      dialog.addEventListener(
        "close",
        () => {
          pending = null;
          const saved = dialog.returnValue === "save";
          declined = !saved;
          resolve(saved);
        },
        { once: true },
      );
    });
  }
  return pending;
}

export function installKeyDialog(onKeyChanged) {
  const dialog = byId("key-dialog");
  byId("key-form").addEventListener("submit", async () => {
    const key = byId("key-input").value.trim();
    const remember = byId("key-remember").checked;
    saveApiKey(key, remember);
    keyAccepted();
    try {
      await login(key, remember); // the cookie for links, images and the 3D view
    } catch {
      // The header still carries the key; the next request says if the server is away.
    }
    onKeyChanged();
  });
  byId("key-cancel").addEventListener("click", () => dialog.close("cancel"));
  byId("key-forget").addEventListener("click", () => {
    forgetApiKey();
    logout().catch(() => {});
    byId("key-input").value = "";
    dialog.close("cancel");
    onKeyChanged();
  });
  byId("key-button").addEventListener("click", () => askForApiKey(null, { force: true }));
}
