// Drives the web studio in headless Chromium (Debian's, through playwright-core) for
// tests/web.rs: waits for the studio to show the first clip and finish solving, takes a
// screenshot once the video frame is up, scrubs with the keyboard and the timeline, takes another, and prints one
// JSON line with what it saw. Usage: node drive.mjs URL OUT_DIR [SOLVE_TIMEOUT_S]
import { chromium } from "playwright-core";

const [url, outDir, solveTimeoutS = "300"] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.MESHMIMIC_CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader",
  ],
});
const result = { logs: [] };
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  page.on("console", (m) => result.logs.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => result.logs.push(`pageerror: ${e}`));
  // Every task that held the page's one thread for over 50 ms (Chromium's long tasks):
  // how long the studio stalls the page while it solves.
  await page.addInitScript(() => {
    window.__longTasks = [];
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) window.__longTasks.push(Math.round(e.duration));
    }).observe({ type: "longtask", buffered: true });
  });
  const t0 = Date.now();
  await page.goto(url);
  // The studio reports its state in the title: "… — <clip> — frame t/n — <stage>".
  await page.waitForFunction(() => /frame \d+\/\d+/.test(document.title), null, { timeout: 120000 });
  result.first_frame_ms = Date.now() - t0;
  result.first_title = await page.title();
  await page.waitForFunction(() => /solved|error/.test(document.title), null,
    { timeout: Number(solveTimeoutS) * 1000, polling: 500 });
  result.solved_ms = Date.now() - t0;
  result.solved_title = await page.title();
  const tasks = await page.evaluate(() => window.__longTasks);
  result.long_tasks = tasks.length;
  result.longest_task_ms = tasks.length ? Math.max(...tasks) : 0;
  result.long_task_total_ms = tasks.reduce((a, b) => a + b, 0);
  // The studio's own count: its longest single solver step (painting not included).
  result.longest_step = result.logs.filter((l) => l.includes("longest solver step")).pop() || null;
  // The video panel's frame: the title says "(video)" once its texture is up (and
  // "(depth)" if the frame could not be fetched, which the test reports).
  await page.waitForFunction(() => /\((video|depth)\)/.test(document.title), null,
    { timeout: 30000 }).catch(() => {});
  // Let the last repaint land.
  await page.waitForTimeout(1000);
  result.shot_title = await page.title();
  await page.screenshot({ path: `${outDir}/web.png` });
  // Scrub: focus the canvas (a click on the status bar, which does nothing), five frames
  // forward with the arrow key, then ten more with shift.
  await page.mouse.click(1000, 792);
  for (let i = 0; i < 5; i++) await page.keyboard.press("ArrowRight");
  await page.keyboard.down("Shift");
  await page.keyboard.press("ArrowRight");
  await page.keyboard.up("Shift");
  await page.waitForFunction(() => /frame 15\/\d+ \((video|depth)\)/.test(document.title), null,
    { timeout: 30000 }).catch(() => {});
  await page.waitForTimeout(1000);
  result.scrubbed_title = await page.title();
  // The long tasks after the solve (scrubbing: painting alone, no solver step), to tell
  // the page's painting from the solvers' share.
  const after = (await page.evaluate(() => window.__longTasks)).slice(tasks.length);
  result.idle_long_tasks = after.length;
  result.idle_longest_task_ms = after.length ? Math.max(...after) : 0;
  await page.screenshot({ path: `${outDir}/web_scrubbed.png` });
} catch (e) {
  result.error = String(e);
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
