/* SPDX-License-Identifier: Apache-2.0 */
/* Baseline image for the linked sizes of tools/footprint.py: the minimal
 * runtime with nothing in it. */
int main(void)
{
    return 0;
}
