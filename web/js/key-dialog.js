// The API key dialog: opened on a 401 (or by the header button); the key is kept in the browser.

import { apiKey, forgetApiKey, saveApiKey } from "./api.js";
import { byId } from "./dom.js";

let pending = null;

/** Ask for a key; resolves true when one was entered, false on cancel. */
export function askForApiKey(message) {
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
          resolve(dialog.returnValue === "save");
        },
        { once: true },
      );
    });
  }
  return pending;
}

export function installKeyDialog(onKeyChanged) {
  const dialog = byId("key-dialog");
  byId("key-form").addEventListener("submit", () => {
    saveApiKey(byId("key-input").value.trim(), byId("key-remember").checked);
    onKeyChanged();
  });
  byId("key-cancel").addEventListener("click", () => dialog.close("cancel"));
  byId("key-forget").addEventListener("click", () => {
    forgetApiKey();
    byId("key-input").value = "";
    dialog.close("cancel");
    onKeyChanged();
  });
  byId("key-button").addEventListener("click", () => askForApiKey(null));
}
