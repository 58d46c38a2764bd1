// The operator's panel: status strip and E-STOP always on top, then the page of the hash route.
import { render } from "preact";
import { useEffect, useState } from "preact/hooks";

import { API } from "./api.js";
import { CampaignsPage } from "./campaigns.js";
import { connect, refreshState } from "./connection.js";
import { html } from "./html.js";
import { LivePage } from "./live.js";
import { RunPage, RunsPage } from "./runs.js";
import { SettingsPage } from "./settings.js";
import { Notices, StatusStrip } from "./status.js";
import { stats, store, useStore } from "./store.js";

const PAGES = [
  ["live", "Live"],
  ["settings", "Settings"],
  ["runs", "Runs"],
  ["campaigns", "Campaigns"],
];

function useRoute() {
  const read = () => (location.hash.replace(/^#\/?/, "") || "live").split("/");
  const [route, setRoute] = useState(read);
  useEffect(() => {
    const changed = () => setRoute(read());
    addEventListener("hashchange", changed);
    return () => removeEventListener("hashchange", changed);
  }, []);
  return route;
}

function TokenPrompt() {
  const [token, setToken] = useState("");
  const [refused, setRefused] = useState(false);
  const submit = async (event) => {
    event.preventDefault();
    // The server keeps it in an HttpOnly cookie (Secure over TLS): no script reads it again.
    const reply = await fetch(`${API}/session`, {
      method: "POST",
      headers: { Authorization: `Bearer ${token.trim()}` },
      credentials: "same-origin",
    }).catch(() => null);
    if (!reply || !reply.ok) {
      setRefused(true);
      return;
    }
    await refreshState(); // opens the telemetry socket once the token is accepted
  };
  return html`<form class="token" onSubmit=${submit}>
    <h2>This rig needs a token</h2>
    <p>Paste the token you were given (observer or operator). The server keeps it in a cookie for this site that no page script can read.</p>
    <label>token <input type="password" name="token" value=${token} autocomplete="off"
      onInput=${(e) => setToken(e.target.value)} /></label>
    <button type="submit" disabled=${!token.trim()}>Use this token</button>
    ${refused && html`<p class="error" role="alert">The server did not accept that token.</p>`}
  </form>`;
}

function App() {
  const [page, ...rest] = useRoute();
  const needToken = useStore((s) => s.needToken);
  const known = useStore((s) => s.server !== null); // the server has answered once
  const stale = useStore((s) => s.stale);
  let body;
  if (needToken) body = html`<${TokenPrompt} />`;
  else if (!known) body = html`<p class="waiting">Connecting to the rig…</p>`;
  else if (page === "settings") body = html`<${SettingsPage} />`;
  else if (page === "runs" && rest[0]) body = html`<${RunPage} id=${rest[0]} />`;
  else if (page === "runs") body = html`<${RunsPage} />`;
  else if (page === "campaigns") body = html`<${CampaignsPage} />`;
  else body = html`<${LivePage} />`;
  return html`
    <${StatusStrip} />
    <nav class="pages">
      ${PAGES.map(([name, title]) => html`<a href="#/${name}" class=${page === name ? "current" : ""}>${title}</a>`)}
      <a href="/docs" target="_blank" rel="noopener">API docs</a>
    </nav>
    <${Notices} />
    <main class=${stale ? "stale" : ""}>${body}</main>`;
}

connect();
render(html`<${App} />`, document.getElementById("app"));
window.helixlabPanel = { store, stats }; // for the browser tests and the bench
